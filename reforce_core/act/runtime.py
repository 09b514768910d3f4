"""Running the ACT policy online: the phase clock, the periodic query and the ensembled reference.

``ACTReferencePolicy`` wraps the network with its normalisation: raw history
(rad) and phase in, chunks of q* (rad, inside the joint limits) and F* (N,
≥ 0) out. ``ACTRuntime`` is what act_node and the learned-reference
evaluation run at the control rate:

- ``observe(q)`` adds the runtime history source's joints (commanded or
  observed, the caller's choice) to a control-rate history; a non-finite q
  is refused (counted) and the reference is held until a finite one comes;
- ``tick(now_s)`` queries the policy when a query is due (every
  ``control_rate / query_rate`` steps), blends every active chunk for the
  current step (``TemporalEnsembler``) and returns (q*, F*). A query slot
  skipped because ticks came late, or a query whose computation took longer
  than the query period, is a missed deadline (counted).
- The phase clock: tau = min((now − start) / nominal_duration, 1), the
  nominal duration defaulting to the checkpoint's mean demonstration length.
- An optional slow approach (``ApproachLimitConfig``, off by default): where the
  F* forecast of the known chunks expects contact, or where a finger's closure in
  the history's latest joints reaches a set configuration, q*'s flexion joints
  close no faster than a set rate (``reforce_core.act.approach``).
- ``background_query``: a due query runs on a worker thread instead of inside
  ``tick``, which returns at once with the chunks it already has; the new chunk
  joins the ensemble (anchored at the step it was asked for) on the first tick
  after it finished. A control loop then never waits for the network (act_node
  publishes at 100 Hz while a query takes tens of ms). A slot that comes due
  while the previous query still runs is skipped and counted as a missed
  deadline. Off (the evaluation's deterministic timing) by default.
"""
from __future__ import annotations

import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from reforce_core.act.approach import ApproachLimitConfig, ApproachLimiter
from reforce_core.act.checkpoint import load_act_checkpoint, policy_from_payload
from reforce_core.act.dataset import phase_features
from reforce_core.act.ensembling import DEFAULT_RECENCY, TemporalEnsembler
from reforce_core.hand.spec import HandSpec

DEFAULT_QUERY_RATE_HZ = 10.0
HISTORY_SOURCES = ("commanded", "observed")


class ACTReferencePolicy:
    """The trained network with its normalisation, for one task and hand (CPU, eval mode)."""

    def __init__(self, payload: dict, spec: HandSpec | None = None, device: str = "cpu"):
        self.payload = payload
        self.task = payload["task"]
        self.spec = spec or HandSpec.from_dict(payload["hand_spec"])
        self.network, self.normalizer, self.config = policy_from_payload(payload)
        self.device = torch.device(device)
        self.network.to(self.device)
        summary = payload["dataset_summary"]
        self.nominal_duration_s = float(summary["nominal_duration_s"])
        self.control_rate_hz = float(summary["control_rate_hz"])
        self.timeline_fractions = dict(summary.get("timeline_fractions") or {})

    @classmethod
    def from_checkpoint(cls, path: Path | str, task: str | None = None, spec: HandSpec | None = None,
                        device: str = "cpu") -> "ACTReferencePolicy":
        return cls(load_act_checkpoint(path, task=task, spec=spec), spec=spec, device=device)

    @property
    def chunk_length(self) -> int:
        return self.config.chunk_length

    def history_span_steps(self) -> int:
        """Control steps the history reaches back (including the current frame)."""
        return (self.config.history_frames - 1) * self.config.history_stride + 1

    def forward_standardized(self, history_bar: torch.Tensor, phase: torch.Tensor):
        """The bare network call (what the bench compares a full query against)."""
        with torch.inference_mode():
            return self.network(history_bar, phase)

    def query(self, history: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """history [H, J] rad (oldest first), tau in [0, 1] -> (q* [C, J] rad in limits, F* [C, F] N ≥ 0)."""
        history = np.asarray(history, dtype=np.float64)
        expected = (self.config.history_frames, self.spec.n_joints)
        if history.shape != expected:
            raise ValueError(f"ACT history must be {expected}, got {history.shape}")
        if not np.isfinite(history).all():
            raise ValueError("ACT history holds non-finite joint angles")
        bar = torch.as_tensor(self.normalizer.standardize_joints(history)[None], dtype=torch.float32,
                              device=self.device)
        phase = torch.as_tensor(phase_features(np.clip(tau, 0.0, 1.0))[None], dtype=torch.float32,
                                device=self.device)
        q_bar, f_bar = self.forward_standardized(bar, phase)
        q = self.spec.clip(self.normalizer.unstandardize_joints(q_bar[0].cpu().numpy()))
        force = self.normalizer.unstandardize_forces(f_bar[0].cpu().numpy())
        return q, force


@dataclass(frozen=True)
class ACTTick:
    """One control step's reference: q_ref [J] rad, force_ref [F] N (None before the first query);
    queried: a query's chunk joined the ensemble on this tick (in the foreground: the query ran in it);
    holding: the reference is held (why in ``reason``)."""

    q_ref: np.ndarray | None
    force_ref: np.ndarray | None
    queried: bool
    holding: bool
    reason: str = ""


class ACTRuntime:
    """The periodic query loop with temporal ensembling and the phase clock (no ROS); ``approach``: the
    slow approach where contact is expected (None or ``closing_rate_rad`` 0: off); ``background_query``:
    queries run on a worker thread (``close()`` stops it)."""

    def __init__(self, policy: ACTReferencePolicy, control_rate_hz: float | None = None,
                 query_rate_hz: float = DEFAULT_QUERY_RATE_HZ, recency: float = DEFAULT_RECENCY,
                 nominal_duration_s: float | None = None, approach: ApproachLimitConfig | None = None,
                 background_query: bool = False):
        self.policy = policy
        self.background_query = bool(background_query)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="act-query") \
            if self.background_query else None
        self._in_flight: tuple[int, Future] | None = None   # (anchor step, the running query)
        self.approach = approach or ApproachLimitConfig()
        self.approach_limiter = ApproachLimiter(self.approach, policy.spec)
        self.control_rate_hz = float(control_rate_hz or policy.control_rate_hz)
        if not self.control_rate_hz > 0 or not query_rate_hz > 0:
            raise ValueError("control_rate_hz and query_rate_hz must be positive")
        if query_rate_hz > self.control_rate_hz:
            raise ValueError(f"query_rate_hz ({query_rate_hz}) cannot exceed control_rate_hz ({self.control_rate_hz})")
        self.query_period_steps = max(1, int(round(self.control_rate_hz / query_rate_hz)))
        self.nominal_duration_s = float(nominal_duration_s if nominal_duration_s is not None
                                        else policy.nominal_duration_s)
        if not self.nominal_duration_s > 0:
            raise ValueError(f"nominal_duration_s must be positive, got {self.nominal_duration_s}")
        self.ensembler = TemporalEnsembler(policy.chunk_length, recency)
        self._history: deque[np.ndarray] = deque(maxlen=policy.history_span_steps())
        self.queries = 0
        self.missed_deadlines = 0
        self.refused_inputs = 0
        self.query_durations_s: list[float] = []
        self._start_s: float | None = None
        self._next_query_step = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._bad_input = False

    # ---------------------------------------------------------------- inputs
    def reset(self, q_initial: np.ndarray, start_s: float | None = None) -> None:
        """Start an episode: the history filled with ``q_initial`` [J] rad; the phase clock starts at
        ``start_s`` (s; default: the first tick)."""
        q = np.asarray(q_initial, dtype=np.float64)
        if q.shape != (self.policy.spec.n_joints,) or not np.isfinite(q).all():
            raise ValueError(f"q_initial must be {self.policy.spec.n_joints} finite joint angles")
        self._history.clear()
        self._history.extend([q.copy()] * self._history.maxlen)
        self.ensembler.reset()
        self.approach_limiter.reset()
        self._in_flight = None      # a query still running for the last episode: its chunk is dropped
        self._start_s = start_s
        self._next_query_step = 0
        self._last = None
        self._bad_input = False

    def observe(self, q: np.ndarray) -> bool:
        """Add the history source's joints [J] rad for this control step; False (and the reference is
        held) when q is not finite or the wrong size."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.policy.spec.n_joints,) or not np.isfinite(q).all():
            self.refused_inputs += 1
            self._bad_input = True
            return False
        self._bad_input = False
        self._history.append(q.copy())
        return True

    # ------------------------------------------------------------------ tick
    def phase(self, now_s: float) -> float:
        """tau in [0, 1] at ``now_s``."""
        start = now_s if self._start_s is None else self._start_s
        return float(min(max((now_s - start) / self.nominal_duration_s, 0.0), 1.0))

    def history_frames(self) -> np.ndarray:
        """Q_t [H, J] rad: every ``history_stride``-th frame of the control-rate history, oldest first."""
        frames = list(self._history)
        stride = self.policy.config.history_stride
        picked = frames[::-1][::stride][:self.policy.config.history_frames][::-1]
        return np.stack(picked)

    def tick(self, now_s: float) -> ACTTick:
        """The reference for the control step at ``now_s`` (s, any monotonic clock)."""
        if self._start_s is None:
            self._start_s = float(now_s)
        if not self._history:
            raise RuntimeError("call reset(q_initial) before tick")
        if self._bad_input:
            return self._hold("the history source gave non-finite joints")
        step = int(round((now_s - self._start_s) * self.control_rate_hz))
        queried = self._collect_finished_query()
        if step >= self._next_query_step:
            late_slots = (step - self._next_query_step) // self.query_period_steps
            self.missed_deadlines += late_slots
            if self._in_flight is not None:
                self.missed_deadlines += 1     # the previous background query still runs: this slot is skipped
            elif self._worker is None:
                self._add_chunk(step, *self._timed_query(self.history_frames(), self.phase(now_s)))
                queried = True
            else:
                self._in_flight = (step, self._worker.submit(self._timed_query, self.history_frames(),
                                                             self.phase(now_s)))
            self._next_query_step += self.query_period_steps * (late_slots + 1)
        blended = self.ensembler.value(step)
        if blended is None:
            return self._hold("no active chunk covers this step")
        q_ref = self.policy.spec.clip(blended[0])
        force_ref = np.maximum(blended[1], 0.0)
        if self.approach.enabled:
            forecast = self.ensembler.forecast_max(step, self.approach.preview_steps, kind=1)
            q_ref = self.approach_limiter.apply(q_ref, np.maximum(forecast, 0.0), self._history[-1])
        self._last = (q_ref, force_ref)
        return ACTTick(q_ref.copy(), force_ref.copy(), queried, False)

    def _timed_query(self, history: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(q* chunk, F* chunk, the query's duration in s)."""
        started = time.perf_counter()
        q_chunk, f_chunk = self.policy.query(history, tau)
        return q_chunk, f_chunk, time.perf_counter() - started

    def _add_chunk(self, step: int, q_chunk: np.ndarray, f_chunk: np.ndarray, duration_s: float) -> None:
        """A finished query's chunk joins the ensemble at its anchor ``step``. In the foreground a query
        longer than the query period is a missed deadline; in the background the slot it overran is."""
        self.query_durations_s.append(duration_s)
        if self._worker is None and duration_s > self.query_period_steps / self.control_rate_hz:
            self.missed_deadlines += 1
        self.ensembler.add(step, q_chunk, f_chunk)
        self.queries += 1

    def _collect_finished_query(self) -> bool:
        """Add the background query's chunk if it has finished (its error, if it raised, is raised
        here); True when one was added."""
        if self._in_flight is None or not self._in_flight[1].done():
            return False
        step, future = self._in_flight
        self._in_flight = None
        self._add_chunk(step, *future.result())
        return True

    @property
    def query_running(self) -> bool:
        """A background query was asked for and its chunk has not joined the ensemble yet."""
        return self._in_flight is not None

    def wait_for_query(self, timeout_s: float | None = None) -> bool:
        """Block until the running background query has finished (its chunk joins at the next tick);
        False when it has not within ``timeout_s``. For shutdown, tests and benchmarks."""
        if self._in_flight is None:
            return True
        try:
            self._in_flight[1].exception(timeout=timeout_s)
        except TimeoutError:
            return False
        return True

    def close(self) -> None:
        """Stop the background worker (waits for a running query); a no-op in the foreground."""
        if self._worker is not None:
            self._worker.shutdown(wait=True, cancel_futures=True)

    def _hold(self, reason: str) -> ACTTick:
        if self._last is None:
            return ACTTick(None, None, False, True, reason)
        return ACTTick(self._last[0].copy(), self._last[1].copy(), False, True, reason)

    def stats(self) -> dict:
        durations = np.asarray(self.query_durations_s) * 1e3
        return {"queries": self.queries, "missed_deadlines": self.missed_deadlines,
                "background_query": self.background_query,
                "refused_inputs": self.refused_inputs,
                "approach_limited_steps": self.approach_limiter.limited_steps,
                "query_ms_p50": float(np.percentile(durations, 50)) if durations.size else float("nan"),
                "query_ms_p99": float(np.percentile(durations, 99)) if durations.size else float("nan")}
