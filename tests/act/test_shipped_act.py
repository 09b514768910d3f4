"""The shipped ACT reference policies load for their task and hand, and serve a sane reference."""
import numpy as np
import pytest

from reforce_core.act.checkpoint import ACTCheckpointError, load_act_checkpoint
from reforce_core.act.runtime import ACTReferencePolicy, ACTRuntime
from reforce_core.evaluation.tasks import TASK_NAMES, task_spec
from reforce_core.paths import models_dir


@pytest.mark.parametrize("task", TASK_NAMES)
def test_shipped_act_policy_serves_its_task(task, hand_spec):
    path = models_dir() / task_spec(task).checkpoint_file
    policy = ACTReferencePolicy.from_checkpoint(path, task=task, spec=hand_spec)
    summary = policy.payload["dataset_summary"]
    assert summary["demonstrations"] == 40
    demo_length_s = policy.nominal_duration_s   # the mean demonstration length, simulated seconds
    assert demo_length_s > 1.0 and 5.0 > demo_length_s
    assert policy.config.history_frames == 9 and policy.config.chunk_length == 32
    runtime = ACTRuntime(policy)
    q0 = hand_spec.clip(np.zeros(hand_spec.n_joints))
    runtime.reset(q0, start_s=0.0)
    peak = np.zeros(hand_spec.n_fingers)
    for t in range(int(policy.nominal_duration_s * 100)):
        tick = runtime.tick(t / 100.0)
        runtime.observe(tick.q_ref)
        peak = np.maximum(peak, tick.force_ref)
    # The learned force intent rises above zero and stays under the task's threshold.
    assert 0.05 < peak.max() < task_spec(task).force_threshold_n
    other = next(t for t in TASK_NAMES if t != task)
    with pytest.raises(ACTCheckpointError, match=f"not for task '{other}'"):
        load_act_checkpoint(path, task=other)
