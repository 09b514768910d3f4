"""Why a force cap leaves over-force trials: eval-learned's trials, one composition, with every over-force event.

Takes eval-learned's arguments (the cap flags included), runs the trials in this process (one worker) and
prints, per over-force trial and finger, when the true force crossed the task threshold (first sample in
contact or after), the phase, true vs measured force, the rise on that step, the closing speed and the
command's lead; then a summary (``reforce_core.evaluation.over_force``), the first-contact force against
the finger's closing speed over every contact, and per finger where its first contacts were: its closure
(``HandSpec.finger_closure``, the sum of its flexion joints, rad) observed at the touch and commanded one step
before, as percentiles (what act_node's ``approach_contact_closure_rad`` is chosen from); and the commands' chatter in
contact (``metrics.command_chatter``: finger-ticks where a flexion command reversed a step of over 0.04 rad on the next
tick while the finger touched, and the trials with any). Use a tuning seed (not
the reported one), e.g.
    PYTHONPATH=. .venv/bin/python scripts/diagnose_force_cap.py --task tongs --trials 30 --seed 100 \
        --compositions reforce --force-cap 2.5 --cap-hold-fraction 0.6 --cap-from-observed [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch

from reforce_core.act.runtime import ACTReferencePolicy
from reforce_core.controllers.registry import make_controller
from reforce_core.evaluation.cli import learned_config_from_args, register_learned
from reforce_core.evaluation.learned import COMPOSITIONS, score_trial, simulate_trial, trial_world
from reforce_core.evaluation.metrics import CONTACT_THRESHOLD_N, command_chatter
from reforce_core.evaluation.over_force import over_force_events, summarize_events
from reforce_core.evaluation.tasks import task_spec
from reforce_core.hand import load_hand_spec

SPEED_BINS_RAD = (0.0, 0.005, 0.01, 0.02, 0.04, np.inf)   # closing speed, rad per control step (flexion sum)
CLOSURE_PERCENTILES = (5, 50, 95)                          # of a finger's closure at its first contacts


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="diagnose_force_cap")
    register_learned(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["eval-learned", *argv])
    config = learned_config_from_args(args)
    if len(config.compositions) != 1:
        parser.error("give one composition (--compositions reforce)")
    composition = config.compositions[0]
    torch.set_num_threads(1)   # as eval-learned's workers: one thread per process
    spec = load_hand_spec()
    task = task_spec(config.task)
    policy = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task=task.name, spec=spec)
    kwargs = {"checkpoint": config.reforce_checkpoint} if config.reforce_checkpoint else {}
    controller = make_controller(COMPOSITIONS[composition], spec, **kwargs)
    print(f"{task.name}, threshold {task.force_threshold_n:g} N, {composition}, seed {config.seed}, "
          f"force cap {config.live_loop_config.describe_cap()}")
    events_by_trial, contacts, outcomes = {}, [], []
    touch_closures = {name: {"observed": [], "commanded": []} for name in spec.finger_names}   # rad
    chatter = {"finger_ticks": 0, "contact_finger_ticks": 0, "trials_with_chatter": 0}
    for trial in range(config.trials):
        world = trial_world(task, policy, trial, config.seed, config.suite, spec)
        rows, steps, failure, act_stats = simulate_trial(world, controller, policy, spec, config)
        outcomes.append(score_trial(rows, world, composition, task, steps, failure, act_stats))
        dt = world.sim_config.control_dt_s
        events = over_force_events(rows, task.force_threshold_n, spec, dt, world.timeline_s["squeeze_end"],
                                   world.timeline_s["hold_end"], steps)
        events_by_trial[trial] = events
        for e in events:
            print(f"trial {trial:3d} {world.perturbation.family:12s} {e.finger:6s} touch {e.touch_step:3d} "
                  f"cross {e.crossing_step:3d} {'first sample' if e.first_sample else 'in contact  '} {e.phase:10s} "
                  f"true {e.true_before_n:5.2f} -> {e.true_at_crossing_n:5.2f} N, measured {e.measured_before_n:5.2f} "
                  f"-> {e.measured_at_crossing_n:5.2f} N, speed {e.closing_speed_rad:+.3f} rad/step, "
                  f"lead {e.lead_rad:+.3f} rad, {e.steps_over} steps over, {e.cause}")
        chattered, in_contact = command_chatter(rows["q_cmd"][:steps], rows["force"][:steps], spec)
        chatter["finger_ticks"] += chattered
        chatter["contact_finger_ticks"] += in_contact
        chatter["trials_with_chatter"] += int(chattered > 0)
        force_true = rows["force_true"][:steps]
        for finger in range(spec.n_fingers):
            touching = force_true[:, finger] > CONTACT_THRESHOLD_N
            t0 = int(np.argmax(touching))
            if touching.any() and t0 >= 2:
                joints = spec.finger_flexion_joints(finger)
                speed = float(np.sum(rows["q_obs"][t0 - 1, joints] - rows["q_obs"][t0 - 2, joints]))
                contacts.append((speed, float(force_true[t0, finger])))
                name = spec.finger_names[finger]
                touch_closures[name]["observed"].append(float(spec.finger_closure(rows["q_obs"][t0])[finger]))
                touch_closures[name]["commanded"].append(float(spec.finger_closure(rows["q_cmd"][t0 - 1])[finger]))
    summary = summarize_events(events_by_trial, task.force_threshold_n)
    done = [o for o in outcomes if not o["failed"]]
    summary.update(trials=config.trials, force_safe_success=int(sum(o["success"] for o in outcomes)),
                   e_f_n=float(np.mean([o["e_f"] for o in done])) if done else float("nan"))
    contacts = np.array(contacts).reshape(-1, 2)
    bins = []
    for lo, hi in zip(SPEED_BINS_RAD[:-1], SPEED_BINS_RAD[1:]):
        inside = contacts[(contacts[:, 0] >= lo) & (contacts[:, 0] < hi), 1] if len(contacts) else np.zeros(0)
        if inside.size:
            bins.append({"speed_rad_per_step": [lo, None if np.isinf(hi) else hi], "contacts": int(inside.size),
                         "first_sample_force_mean_n": float(inside.mean()),
                         "first_sample_force_max_n": float(inside.max())})
    summary["first_contact_force_by_closing_speed"] = bins
    summary["chatter_in_contact"] = chatter
    summary["first_contact_closure_rad"] = {
        name: {"contacts": len(c["observed"]),
               **{f"{kind}_p{p}": float(np.percentile(c[kind], p)) for kind in ("observed", "commanded")
                  for p in CLOSURE_PERCENTILES}} if c["observed"] else {"contacts": 0}
        for name, c in touch_closures.items()}
    print(json.dumps(summary, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"summary": summary, "events": {t: [e.to_dict() for e in ev] for t, ev in events_by_trial.items()
                                                       if ev}}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
