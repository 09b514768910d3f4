"""reforce_core.parallel: one config, one executor; results in task order whatever the backend."""
from __future__ import annotations

import argparse
import os

import pytest

from reforce_core.parallel import (
    BACKENDS,
    ParallelConfig,
    TaskExecutor,
    TaskFailed,
    add_parallel_arguments,
    map_tasks,
    parallel_config_from_args,
)


def square_with_pid(task: int) -> tuple[int, int]:
    return task * task, os.getpid()


def fails_on_three(task: int) -> int:
    if task == 3:
        raise KeyError("three")
    return task


def test_the_config_is_validated_with_one_line_errors():
    assert ParallelConfig().inline and not ParallelConfig(workers=2).inline
    for kwargs, message in ((dict(backend="slurm"), "unknown backend 'slurm'; valid backends: process, ray"),
                            (dict(workers=0), "'workers' must be"), (dict(workers=1.5), "'workers' must be"),
                            (dict(ray_address="host:6379"), "only meaningful with backend 'ray'")):
        with pytest.raises(ValueError, match=message):
            ParallelConfig(**kwargs)


def test_inline_and_pool_give_the_same_results_in_task_order():
    tasks = list(range(7))
    inline = map_tasks(square_with_pid, tasks, ParallelConfig(), progress=False)
    pooled = map_tasks(square_with_pid, tasks, ParallelConfig(workers=2), progress=False)
    assert [r for r, _ in inline] == [r for r, _ in pooled] == [t * t for t in tasks]
    assert {pid for _, pid in inline} == {os.getpid()}
    assert os.getpid() not in {pid for _, pid in pooled}        # the pool really ran elsewhere


def test_a_failing_task_is_named_and_a_finished_one_comes_back_smallest_key_first():
    with pytest.raises(TaskFailed, match=r"a worker failed on task 3: KeyError\('three'\)"):
        map_tasks(fails_on_three, list(range(5)), ParallelConfig(workers=2), progress=False)
    with TaskExecutor(square_with_pid, ParallelConfig()) as executor:
        for key in (5, 2):
            executor.submit(key, key)
        assert executor.in_flight == 2
        assert executor.next_done()[0] == 5               # inline: the oldest, run when asked for
        assert executor.next_done()[1][0] == 4
        with pytest.raises(RuntimeError, match="no task in flight"):
            executor.next_done()


def test_every_command_spells_the_parallel_options_the_same_way():
    from reforce_core.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parallel_commands = []
    for name, command in subparsers.choices.items():
        flags = {s for action in command._actions for s in action.option_strings}
        if flags & {"--workers", "--backend", "--ray-address", "--address"}:
            assert {"--workers", "--backend", "--ray-address"} <= flags and "--address" not in flags, name
            backend = next(a for a in command._actions if "--backend" in a.option_strings)
            assert tuple(backend.choices) == BACKENDS, name
            parallel_commands.append(name)
    assert {"gen-data", "eval", "tune-admittance", "ablation", "closed-loop-samples"} <= set(parallel_commands)
    own = argparse.ArgumentParser()
    add_parallel_arguments(own)
    assert parallel_config_from_args(own.parse_args(["--backend", "ray", "--workers", "3", "--ray-address",
                                                     "head:6379"])) == ParallelConfig("ray", 3, "head:6379")
