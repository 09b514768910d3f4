"""Temporal ensembling of overlapping ACT chunks.

Each query at control step s yields a chunk c_s[k] for steps s + k,
k = 0 … C−1. At step t every active chunk (s ≤ t < s + C) contributes
c_s[t − s] with weight

    w_s = exp(−m · age_s),   age_s = number of queries made after s,

so with the default m > 0 the most recent query weighs most ("slightly larger
weights for more recent queries", paper §3.3). ``recency`` m is a parameter:
m = 0 averages equally; m < 0 weighs the oldest most, which is LeRobot's
default (exp(−0.01·i) with i = 0 the oldest chunk).
"""
from __future__ import annotations

from collections import deque

import numpy as np

DEFAULT_RECENCY = 0.1


class TemporalEnsembler:
    """Keeps the active chunks (at most ceil(C / query period) of them) and blends them per step."""

    def __init__(self, chunk_length: int, recency: float = DEFAULT_RECENCY):
        if chunk_length < 1:
            raise ValueError(f"chunk_length must be positive, got {chunk_length}")
        if not np.isfinite(recency):
            raise ValueError(f"recency must be finite, got {recency}")
        self.chunk_length = int(chunk_length)
        self.recency = float(recency)
        self._chunks: deque[tuple[int, tuple[np.ndarray, ...]]] = deque()

    def reset(self) -> None:
        self._chunks.clear()

    def add(self, query_step: int, *chunks: np.ndarray) -> None:
        """Add the chunks ([C, D] each, e.g. q* and F*) predicted by the query at ``query_step``."""
        arrays = tuple(np.asarray(c, dtype=np.float64) for c in chunks)
        for a in arrays:
            if a.ndim != 2 or a.shape[0] != self.chunk_length:
                raise ValueError(f"a chunk must be [{self.chunk_length}, D], got {a.shape}")
        if self._chunks and query_step <= self._chunks[-1][0]:
            raise ValueError(f"query step {query_step} is not after the previous query ({self._chunks[-1][0]})")
        self._chunks.append((int(query_step), arrays))

    def weights(self, step: int) -> tuple[list[int], np.ndarray]:
        """The active chunks' query steps at ``step`` (oldest first) and their normalised weights."""
        self._drop_expired(step)
        return self._weights(step)

    def _weights(self, step: int) -> tuple[list[int], np.ndarray]:
        active = [(i, s) for i, (s, _) in enumerate(self._chunks) if 0 <= step - s < self.chunk_length]
        if not active:
            return [], np.zeros(0)
        newest = len(self._chunks) - 1
        ages = np.array([newest - i for i, _ in active], dtype=np.float64)
        w = np.exp(-self.recency * ages)
        return [s for _, s in active], w / w.sum()

    def value(self, step: int) -> tuple[np.ndarray, ...] | None:
        """The blended prediction for ``step`` (one array per chunk kind), or None if no chunk covers it."""
        self._drop_expired(step)
        return self._blend(step)

    def forecast_max(self, step: int, horizon: int, kind: int) -> np.ndarray | None:
        """The largest blended value of chunk kind ``kind`` over steps ``step`` … ``step + horizon − 1``,
        per dimension, from the chunks known now (a look ahead: nothing is dropped); None if no chunk
        covers ``step``. Steps no chunk reaches yet are left out."""
        best = None
        for ahead in range(max(int(horizon), 1)):
            blended = self._blend(step + ahead, kinds=(kind,))
            if blended is None:
                break
            best = blended[0] if best is None else np.maximum(best, blended[0])
        return best

    def _blend(self, step: int, kinds: tuple[int, ...] | None = None) -> tuple[np.ndarray, ...] | None:
        """The blended prediction for ``step`` of the chunk kinds ``kinds`` (all when None), nothing dropped."""
        steps, w = self._weights(step)
        if not steps:
            return None
        by_step = dict(self._chunks)
        if kinds is None:
            kinds = tuple(range(len(by_step[steps[0]])))
        return tuple(sum(wi * by_step[s][k][step - s] for s, wi in zip(steps, w)) for k in kinds)

    def _drop_expired(self, step: int) -> None:
        while self._chunks and step - self._chunks[0][0] >= self.chunk_length and len(self._chunks) > 1:
            self._chunks.popleft()

    @property
    def active_queries(self) -> list[int]:
        return [s for s, _ in self._chunks]
