"""Retargeting objectives: which keypoint vectors the robot must reproduce, with what weights.

An objective is a set of vectors ``task - origin`` between keypoints (indices into the 21-point
layout). Per frame it turns the human keypoints (m, hand frame) into target vectors (m) and
weights; the solver then minimises ``sum_k w_k |v_k(q) - t_k|^2`` over the robot's keypoints.

* ``vector``: the wrist-to-fingertip vector of each finger, the human vector times that finger's
  scale (the "vector retargeting" of dex-retargeting, with per-finger scaling).
* ``finger``: per finger, the vectors from its base keypoint (thumb CMC, other MCPs) to its middle
  keypoint (thumb MCP, other PIPs) and to its tip, the human vectors times that finger's scale
  (robot / human base-to-tip length). The finger's curl alone sets them, not where its base sits
  on the palm, so an operator whose palm and fingers are in other proportions than the robot's
  (every person) is retargeted without a joint error; the two vectors fix how the curl splits
  between the finger's joints, which one wrist-to-tip vector leaves to noise near the extended pose.
* ``dexpilot``: DexPilot (Handa et al. 2020) as dex-retargeting adapts it to five fingers: the
  fingertip-to-fingertip vectors of every finger pair plus the wrist-to-fingertip vectors. When a
  human thumb-finger distance drops below ``pinch_distance_m`` the pair counts as pinching (until
  it exceeds ``release_distance_m``: hysteresis), its target shrinks to ``pinch_target_m`` along
  the human direction and its weight rises to ``pinch_weight``; a pair of fingers that both pinch
  the thumb and are within ``pinch_distance_m`` of each other is held ``finger_pair_target_m``
  apart with ``finger_pair_weight``. Other pair vectors weigh 1, wrist vectors ``wrist_weight``.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from reforce_core.retarget.keypoints import FINGER_BASES, FINGER_KEYPOINTS, FINGER_ORDER, FINGERTIPS, WRIST


class VectorObjective:
    """Wrist-to-fingertip vectors, scaled per finger.

    Subclasses change which vectors (``origins`` -> ``tasks``, keypoint indices, and ``finger_of_vector``,
    the finger whose scale and weight each takes) and which flat-hand lengths calibrate the scale."""

    origins = np.full(len(FINGERTIPS), WRIST)
    tasks = np.array(FINGERTIPS)
    finger_of_vector = np.arange(len(FINGERTIPS))
    scale_origins = np.full(len(FINGERTIPS), WRIST)
    """The keypoints whose flat-hand distances to ``scale_tasks`` calibrate the finger scaling."""
    scale_tasks = np.array(FINGERTIPS)

    def __init__(self, finger_scaling: np.ndarray, finger_weights: np.ndarray):
        self.base_weights = np.asarray(finger_weights, dtype=float)[self.finger_of_vector]
        self._all_vectors = np.ones(len(self.tasks), dtype=bool)
        self.set_finger_scaling(finger_scaling)

    def restart_vectors(self) -> np.ndarray:
        """Mask of the vectors a restart is judged on (all of them)."""
        return self._all_vectors

    def set_finger_scaling(self, finger_scaling: np.ndarray) -> None:
        self.vector_scaling = np.asarray(finger_scaling, dtype=float)[self.finger_of_vector]

    def reset(self) -> None:
        """Forget per-frame state (none here)."""

    def targets(self, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target vectors ``[K, 3]`` (m) and weights ``[K]`` for human ``keypoints`` ``[21, 3]``."""
        human = keypoints[self.tasks] - keypoints[self.origins]
        return human * self.vector_scaling[:, None], self.base_weights


class FingerVectorObjective(VectorObjective):
    """Base-to-middle and base-to-tip vectors of each finger, scaled per finger (see the module)."""

    origins = np.repeat(np.array(FINGER_BASES), 2)                                    # [10]: finger-major
    tasks = np.array([k for f in FINGER_ORDER for k in (FINGER_KEYPOINTS[f][1], FINGER_KEYPOINTS[f][-1])])
    finger_of_vector = np.repeat(np.arange(len(FINGER_ORDER)), 2)
    scale_origins = np.array(FINGER_BASES)
    scale_tasks = np.array(FINGERTIPS)


class DexPilotObjective:
    """Finger-pair and wrist vectors with DexPilot's distance-dependent pinch weights."""

    scale_origins = np.full(len(FINGERTIPS), WRIST)
    scale_tasks = np.array(FINGERTIPS)

    def __init__(self, finger_scaling: np.ndarray, finger_weights: np.ndarray, *, pinch_distance_m: float,
                 release_distance_m: float, pinch_target_m: float, finger_pair_target_m: float,
                 pinch_weight: float, finger_pair_weight: float, wrist_weight: float):
        n_fingers = len(FINGERTIPS)
        # Pairs (a, b), a < b in finger order; the vector runs from finger b's tip to finger a's tip, so the
        # first n_fingers - 1 pairs are the thumb's (dex-retargeting's order).
        self.pairs = list(combinations(range(n_fingers), 2))
        self.thumb_pairs = [k for k, (a, _) in enumerate(self.pairs) if a == 0]
        self.other_pairs = [k for k, (a, _) in enumerate(self.pairs) if a != 0]
        thumb_pair_of = {b: k for k, (a, b) in enumerate(self.pairs) if a == 0}
        self._pair_thumb_links = np.array([[thumb_pair_of[a], thumb_pair_of[b]]
                                           for a, b in (self.pairs[k] for k in self.other_pairs)]).reshape(-1, 2)
        tips = np.array(FINGERTIPS)
        pair_a = np.array([a for a, _ in self.pairs])
        pair_b = np.array([b for _, b in self.pairs])
        self.origins = np.concatenate([tips[pair_b], np.full(n_fingers, WRIST)])
        self.tasks = np.concatenate([tips[pair_a], tips])
        self._pair_a, self._pair_b = pair_a, pair_b
        self.n_pairs = len(self.pairs)
        self._wrist_vectors = np.arange(self.n_pairs + n_fingers) >= self.n_pairs
        self.pinch_distance_m = pinch_distance_m
        self.release_distance_m = release_distance_m
        self.pinch_target_m = pinch_target_m
        self.finger_pair_target_m = finger_pair_target_m
        self.pinch_weight = pinch_weight
        self.finger_pair_weight = finger_pair_weight
        self.wrist_weight = wrist_weight
        self.finger_weights = np.asarray(finger_weights, dtype=float)
        self.set_finger_scaling(finger_scaling)
        self.pinching = np.zeros(self.n_pairs, dtype=bool)

    def set_finger_scaling(self, finger_scaling: np.ndarray) -> None:
        scaling = np.asarray(finger_scaling, dtype=float)
        # A pair vector spans two fingers: it takes the mean of their scales.
        self.vector_scaling = np.concatenate([0.5 * (scaling[self._pair_a] + scaling[self._pair_b]), scaling])

    def restart_vectors(self) -> np.ndarray:
        """Mask of the vectors a restart is judged on: the wrist-to-tip vectors of fingers in no pinch
        (a pinch pulls its tips off their wrist vectors on purpose)."""
        in_pinch = np.zeros(len(FINGERTIPS), dtype=bool)
        in_pinch[self._pair_a[self.pinching]] = True
        in_pinch[self._pair_b[self.pinching]] = True
        mask = self._wrist_vectors.copy()
        mask[self.n_pairs:] &= ~in_pinch
        return mask

    def reset(self) -> None:
        """Forget the pinch hysteresis state."""
        self.pinching[:] = False

    def targets(self, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target vectors ``[K, 3]`` (m) and weights ``[K]`` for human ``keypoints`` ``[21, 3]``;
        updates the pinch state (so call once per frame)."""
        human = keypoints[self.tasks] - keypoints[self.origins]
        targets = human * self.vector_scaling[:, None]
        distance = np.linalg.norm(human[:self.n_pairs], axis=1)
        thumb = np.array(self.thumb_pairs)
        others = np.array(self.other_pairs, dtype=int)
        pinching = self.pinching
        pinching[thumb[distance[thumb] < self.pinch_distance_m]] = True
        pinching[thumb[distance[thumb] > self.release_distance_m]] = False
        if len(others):
            both = pinching[self._pair_thumb_links[:, 0]] & pinching[self._pair_thumb_links[:, 1]]
            pinching[others] = both & (distance[others] <= self.pinch_distance_m)
        weights = np.concatenate([np.ones(self.n_pairs), np.full(len(FINGERTIPS), self.wrist_weight)])
        weights[:self.n_pairs][thumb] = np.where(pinching[thumb], self.pinch_weight, 1.0)
        if len(others):
            weights[:self.n_pairs][others] = np.where(pinching[others], self.finger_pair_weight, 1.0)
        direction = human[:self.n_pairs] / (distance[:, None] + 1e-9)
        pinch_length = np.full(self.n_pairs, self.finger_pair_target_m)
        pinch_length[thumb] = self.pinch_target_m
        targets[:self.n_pairs] = np.where(pinching[:, None], direction * pinch_length[:, None], targets[:self.n_pairs])
        # Per-finger weights scale every vector that ends on that finger's tip.
        finger_weight = np.concatenate([np.sqrt(self.finger_weights[self._pair_a] * self.finger_weights[self._pair_b]),
                                        self.finger_weights])
        return targets, weights * finger_weight
