"""The policy's forward pass in numpy (no torch), for the runtime.

The trunks and heads of ``model.ReForcePolicy`` are regrouped into a chain of
stages of dense matmuls with no wasted zero blocks:

- stage 1: one matmul, the first layers of all trunks stacked side by side
  (every trunk sees the whole input);
- deeper trunk layers: one matmul per trunk on its own features;
- first head layer: one matmul per trunk, the first layers of all heads that
  trunk feeds placed side by side (they read the same features);
- deeper head layers (narrow): one matmul, all heads' layers block-diagonal.

A stage's outputs are concatenated; ReLU follows every stage but the last,
then Δq = max_joint_update_rad · tanh(·) and a reorder to joint order.
Weights are float32 by default (as trained). Optionally the input
standardisation (x − mean)/std is folded into stage 1, so the runtime feeds
raw (log-transformed) features.
"""
from __future__ import annotations

import re

import numpy as np

from reforce_core.tracker.layout import FingerLayout

# One dense group of a stage: (columns of the previous stage it reads, W^T [in, out], b [out]).
Group = tuple[slice, np.ndarray, np.ndarray]


def _linear_layers(state: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    pattern = re.compile(rf"^{re.escape(prefix)}\.(\d+)\.weight$")
    indices = sorted(int(m.group(1)) for key in state if (m := pattern.match(key)))
    if not indices:
        raise ValueError(f"weights lack layers '{prefix}.*'")
    return [(np.asarray(state[f"{prefix}.{k}.weight"], dtype=np.float64),
             np.asarray(state[f"{prefix}.{k}.bias"], dtype=np.float64)) for k in indices]


def _block_diag(blocks: list[np.ndarray]) -> np.ndarray:
    out = np.zeros((sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)))
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r += b.shape[0]
        c += b.shape[1]
    return out


def _slices(widths: list[int]) -> list[slice]:
    edges = np.cumsum([0] + widths)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


class NumpyPolicy:
    """Δq [..., J] (rad) from a policy input [..., D_in]; see the module docstring."""

    def __init__(self, stages: list[list[Group]], max_joint_update_rad: float, joint_rows: np.ndarray | None,
                 dtype=np.float32):
        self.dtype = np.dtype(dtype)
        self.stages = [[(sl, np.ascontiguousarray(w, dtype=self.dtype), np.ascontiguousarray(b, dtype=self.dtype))
                        for sl, w, b in stage] for stage in stages]
        self.max_joint_update_rad = float(max_joint_update_rad)
        self.joint_rows = joint_rows
        self._widths = [sum(w.shape[1] for _, w, _ in stage) for stage in self.stages]
        self._out_slices = [_slices([w.shape[1] for _, w, _ in stage]) for stage in self.stages]
        self._biases = [np.concatenate([b for _, _, b in stage]) for stage in self.stages]
        self._buffers = [np.zeros(width, dtype=self.dtype) for width in self._widths]
        self._zeros = [np.zeros(width, dtype=self.dtype) for width in self._widths]  # ReLU floor; a scalar 0 is slower

    @property
    def input_dim(self) -> int:
        return self.stages[0][0][1].shape[0]

    @classmethod
    def from_state_dict(cls, state: dict[str, np.ndarray], layout: FingerLayout, max_joint_update_rad: float,
                        dtype=np.float32) -> "NumpyPolicy":
        trunk_names = list(layout.trunk_names)
        trunks = {name: _linear_layers(state, f"trunks.{name}") for name in trunk_names}
        heads = {finger: _linear_layers(state, f"heads.{finger}") for finger in layout.finger_names}
        fingers_of = {t: [f for f, ft in zip(layout.finger_names, layout.finger_trunk) if ft == t] for t in trunk_names}
        if len({len(t) for t in trunks.values()}) != 1 or len({len(h) for h in heads.values()}) != 1:
            raise ValueError("every trunk (and every head) must have the same depth")
        trunk_depth, head_depth = len(trunks[trunk_names[0]]), len(next(iter(heads.values())))

        full = slice(None)
        stages = [[(full, np.hstack([trunks[t][0][0].T for t in trunk_names]),
                    np.concatenate([trunks[t][0][1] for t in trunk_names]))]]
        widths = [trunks[t][0][0].shape[0] for t in trunk_names]
        for k in range(1, trunk_depth):
            ins = _slices(widths)
            stages.append([(ins[i], trunks[t][k][0].T, trunks[t][k][1]) for i, t in enumerate(trunk_names)])
            widths = [trunks[t][k][0].shape[0] for t in trunk_names]
        for k in range(head_depth):
            ins = _slices(widths)
            if k == 0:  # per trunk: its heads side by side, reading the same trunk features
                stage, widths = [], []
                for i, t in enumerate(trunk_names):
                    layers = [heads[f][0] for f in fingers_of[t]]
                    w = np.vstack([wf for wf, _ in layers])
                    stage.append((ins[i], w.T, np.concatenate([bf for _, bf in layers])))
                    widths.append(w.shape[0])
            else:  # deeper head layers are narrow: one block-diagonal matmul over all heads
                layers = [heads[f][k] for t in trunk_names for f in fingers_of[t]]
                w = _block_diag([wf for wf, _ in layers])
                stage, widths = [(full, w.T, np.concatenate([bf for _, bf in layers]))], [w.shape[0]]
            stages.append(stage)
        # Outputs come per trunk, its fingers in finger order; map them back to joint order.
        order = [j for t in trunk_names for f in fingers_of[t]
                 for j in layout.finger_joint_indices[layout.finger_names.index(f)]]
        joint_rows = None
        if order != list(range(len(order))):
            joint_rows = np.empty(len(order), dtype=np.int64)
            joint_rows[order] = np.arange(len(order))
        return cls(stages, max_joint_update_rad, joint_rows, dtype)

    def with_input_standardization(self, mean: np.ndarray, std: np.ndarray) -> "NumpyPolicy":
        """A policy taking raw features r, equal to this one applied to (r − mean)/std."""
        (sl, w, b), = self.stages[0]
        w = w.astype(np.float64)
        folded = (sl, w / std[:, None], b.astype(np.float64) - (mean / std) @ w)
        return NumpyPolicy([[folded], *self.stages[1:]], self.max_joint_update_rad, self.joint_rows, self.dtype)

    def with_first_stage_weights(self, w: np.ndarray, b: np.ndarray) -> "NumpyPolicy":
        """This policy with stage 1 replaced by W^T ``w`` [in, out], bias ``b``."""
        return NumpyPolicy([[(slice(None), w, b)], *self.stages[1:]], self.max_joint_update_rad, self.joint_rows,
                           self.dtype)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Δq for ``x`` [D_in] or [B, D_in]; a new array (float64 when ``x`` is 1-D, else the policy dtype)."""
        if np.ndim(x) == 1:
            return self._single(x)
        h = np.asarray(x, dtype=self.dtype)
        last = len(self.stages) - 1
        for k, stage in enumerate(self.stages):
            h = np.concatenate([h[..., sl] @ w for sl, w, _ in stage], axis=-1) if len(stage) > 1 else \
                h[..., stage[0][0]] @ stage[0][1]
            h += self._biases[k]
            if k < last:
                np.maximum(h, 0.0, out=h)
        np.tanh(h, out=h)
        h *= self.max_joint_update_rad
        return h if self.joint_rows is None else h[..., self.joint_rows]

    def _single(self, x: np.ndarray) -> np.ndarray:
        """One input vector through preallocated buffers (the control-step path)."""
        h = x if x.dtype == self.dtype else x.astype(self.dtype)
        last = len(self.stages) - 1
        for k, stage in enumerate(self.stages):
            out = self._buffers[k]
            for (sl, w, _), out_sl in zip(stage, self._out_slices[k]):
                np.matmul(h[sl], w, out=out[out_sl])
            out += self._biases[k]
            if k < last:
                np.maximum(out, self._zeros[k], out=out)
            h = out
        np.tanh(h, out=h)
        result = h.astype(np.float64)
        result *= self.max_joint_update_rad
        return result if self.joint_rows is None else result[self.joint_rows]
