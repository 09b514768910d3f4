"""The one executor every parallel job uses: a function mapped over tasks, in this process, on a local
process pool or on Ray.

``ParallelConfig`` says where the work runs (``backend`` "process" or "ray", ``workers``, the
``ray_address`` of a cluster); ``TaskExecutor`` runs one function on tasks submitted to it and hands
results back as they finish (the finished one with the smallest key first); ``map_tasks`` runs a
list of tasks and returns their results in task order, with a progress bar.

- process backend, one worker: tasks run here, one at a time, when their result is asked for;
- process backend, several workers: a spawn-context ``ProcessPoolExecutor`` (MuJoCo and fork do
  not mix) whose workers exit when the parent dies, so a killed run leaves no process behind;
- ray backend: a Ray task per task (one CPU each), on the cluster at ``ray_address`` or on a local
  Ray instance started with ``workers`` CPUs; arguments shared by every task go to the object store
  once. Ray is imported only here, and only when asked for.

Results depend only on the tasks, never on the backend or the number of workers.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import os
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Hashable, Sequence

from tqdm import tqdm

BACKENDS = ("process", "ray")
PARENT_CHECK_INTERVAL_S = 1.0
# Variables that keep a worker's BLAS / OpenMP / torch to one thread when workers share few cores.
SINGLE_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def check_backend(name: str) -> str:
    if name not in BACKENDS:
        raise ValueError(f"unknown backend '{name}'; valid backends: {', '.join(BACKENDS)}")
    return name


@dataclass(frozen=True)
class ParallelConfig:
    """Where a parallel job runs: ``backend`` (one of ``BACKENDS``), ``workers`` (processes or Ray CPUs,
    at least 1) and, for Ray only, the ``ray_address`` of a running cluster (None: a local instance)."""

    backend: str = "process"
    workers: int = 1
    ray_address: str | None = None

    def __post_init__(self):
        check_backend(self.backend)
        if isinstance(self.workers, bool) or int(self.workers) != self.workers or self.workers < 1:
            raise ValueError(f"'workers' must be a whole number of at least 1, got {self.workers!r}")
        if self.ray_address is not None and self.backend != "ray":
            raise ValueError("'ray_address' is only meaningful with backend 'ray'")

    @property
    def inline(self) -> bool:
        """Whether tasks run in this process (process backend with one worker)."""
        return self.backend == "process" and self.workers == 1


class TaskFailed(RuntimeError):
    """A task raised in a worker, or its worker died; the message names the task."""


def _exit_when_parent_dies(parent_pid: int) -> None:
    """Pool worker initializer: a killed parent (SIGKILL) must not leave workers behind."""
    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(PARENT_CHECK_INTERVAL_S)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def set_single_thread_environment() -> None:
    """One BLAS / OpenMP / torch thread for processes started from now on (a variable already set is kept)."""
    for variable in SINGLE_THREAD_VARIABLES:
        os.environ.setdefault(variable, "1")


class TaskExecutor:
    """Runs ``fn(*shared, *args)`` for each ``submit(key, *args)``; ``next_done()`` gives (key, result).

    ``describe(key)`` names a task in error messages. ``single_thread_workers``: pool workers get one
    BLAS / OpenMP thread each (``set_single_thread_environment``, set in this process). A ``RuntimeError``
    raised by ``fn`` passes through unchanged; any other failure becomes ``TaskFailed``. Use as a
    context manager (or call ``close``): unfinished tasks are cancelled and a Ray instance this executor
    started is shut down.
    """

    def __init__(self, fn: Callable, config: ParallelConfig, shared: Sequence[Any] = (), *,
                 describe: Callable[[Hashable], str] = str, single_thread_workers: bool = False):
        self._fn, self._config, self._describe = fn, config, describe
        self._shared = tuple(shared)
        self._pending: dict = {}          # handle -> key
        self._finished: list = []         # finished handles not handed out yet
        self._inline: list = []           # (key, args) of inline tasks, in submission order
        self._pool = None
        self._ray = None
        self._started_ray = False
        if config.backend == "ray":
            import ray  # optional: only Ray runs need it

            self._ray = ray
            if not ray.is_initialized():
                if config.ray_address is None:
                    ray.init(num_cpus=config.workers, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(address=config.ray_address, include_dashboard=False, log_to_driver=False)
                self._started_ray = True
            self._remote = ray.remote(num_cpus=1)(fn)
            self._shared = tuple(ray.put(value) for value in self._shared)
        elif not config.inline:
            if single_thread_workers:
                set_single_thread_environment()
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=config.workers, mp_context=multiprocessing.get_context("spawn"),
                initializer=_exit_when_parent_dies, initargs=(os.getpid(),))

    @property
    def in_flight(self) -> int:
        """Tasks submitted and not yet handed back."""
        return len(self._pending) + len(self._inline) + len(self._finished)

    def submit(self, key: Hashable, *args) -> None:
        if self._ray is not None:
            self._pending[self._remote.remote(*self._shared, *args)] = key
        elif self._pool is not None:
            self._pending[self._pool.submit(self._fn, *self._shared, *args)] = key
        else:
            self._inline.append((key, args))

    def next_done(self) -> tuple[Hashable, Any]:
        """The result of a finished task: among those finished, the one with the smallest key (inline
        tasks: the oldest, run now). Blocks until one finishes."""
        if self._inline:
            key, args = self._inline.pop(0)
            return key, self._fn(*self._shared, *args)
        if not self._pending and not self._finished:
            raise RuntimeError("next_done() with no task in flight")
        if not self._finished:
            if self._ray is not None:
                done, _ = self._ray.wait(list(self._pending), num_returns=1)
            else:
                done, _ = concurrent.futures.wait(list(self._pending),
                                                  return_when=concurrent.futures.FIRST_COMPLETED)
            self._finished = sorted(done, key=lambda handle: self._pending[handle])
        handle = self._finished.pop(0)
        key = self._pending.pop(handle)
        try:
            result = self._ray.get(handle) if self._ray is not None else handle.result()
        except RuntimeError:
            raise
        except Exception as err:   # a Ray task error, or BrokenProcessPool: a worker died
            raise TaskFailed(f"a worker failed on {self._describe(key)}: {err!r}") from err
        return key, result

    def close(self) -> None:
        self._inline.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._ray is not None:
            for handle in self._pending:
                self._ray.cancel(handle, force=True)
            self._pending.clear()
            if self._started_ray:
                self._ray.shutdown()
                self._started_ray = False

    def __enter__(self) -> "TaskExecutor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def map_tasks(fn: Callable, tasks: Sequence[Any], config: ParallelConfig, *, progress: bool = True,
              desc: str = "tasks", unit: str = "task", size: Callable[[Any], int] = lambda task: 1,
              single_thread_workers: bool = True) -> list:
    """``[fn(task) for task in tasks]``, run as ``config`` says; results in task order. The progress bar
    (on stderr) counts ``size(task)`` ``unit``s per finished task."""
    results: list = [None] * len(tasks)
    bar = tqdm(total=sum(size(task) for task in tasks), unit=unit, desc=desc, disable=not progress,
               file=sys.stderr)
    try:
        with TaskExecutor(fn, config, describe=lambda i: f"task {i}",
                          single_thread_workers=single_thread_workers) as executor:
            for index, task in enumerate(tasks):
                executor.submit(index, task)
            for _ in tasks:
                index, result = executor.next_done()
                results[index] = result
                bar.update(size(tasks[index]))
    finally:
        bar.close()
    return results


# ------------------------------------------------------------------ command line
def add_parallel_arguments(parser: argparse.ArgumentParser, default_workers: int = 1) -> None:
    """``--backend``, ``--workers`` and ``--ray-address``: one spelling for every command."""
    group = parser.add_argument_group("parallel execution")
    group.add_argument("--backend", choices=BACKENDS, default="process",
                       help="process pool (default) or ray")
    group.add_argument("--workers", type=int, default=default_workers,
                       help=f"parallel workers: processes or Ray CPUs (default {default_workers})")
    group.add_argument("--ray-address", default=None,
                       help="Ray cluster address (default: start a local Ray instance; --backend ray only)")


def parallel_config_from_args(args: argparse.Namespace) -> ParallelConfig:
    """The ``ParallelConfig`` of ``add_parallel_arguments``' options."""
    return ParallelConfig(backend=args.backend, workers=args.workers, ray_address=args.ray_address)
