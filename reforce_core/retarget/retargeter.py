"""Retargeter: human hand keypoints (m, hand frame) -> joint reference q* (rad, in limits).

Built by ``RetargetConfig.build(spec)``. Each call rotates the keypoints by the config's
operator-to-hand rotation, turns them into the objective's target vectors, and solves a
box-constrained Levenberg-Marquardt problem warm-started from the previous frame's solution,
with a small pull toward it; an optional first-order low-pass filter smooths the output.

Restarts. A frame that ends with a vector error above ``restart_error_m`` is solved again from
other starts (a local minimum on a joint bound, the thumb's other branch). When none of them
lowers the cost by at least ``FUTILE_RESTART_GAIN``, the error is the pose's reach floor (an
operator's hand that the robot's cannot match there), not a wrong basin: the following frames,
warm-started in that basin, skip the restarts while their error stays within ``restart_error_m``
of that floor, so a stretch of unreachable poses does not pay three extra solves a frame. A frame
whose error leaves that band restarts (and sets the floor anew); a restart that helps, or
``reset``, clears it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from reforce_core.hand import HandSpec
from reforce_core.retarget.filter import LowPassFilter
from reforce_core.retarget.keypoints import check_keypoints
from reforce_core.retarget.objectives import DexPilotObjective, FingerVectorObjective, VectorObjective
from reforce_core.retarget.robot_keypoints import RobotKeypointModel
from reforce_core.retarget.solver import BoxLevenbergMarquardt

FUTILE_RESTART_GAIN = 0.1
"""Restarts that lower a frame's cost by less than this fraction found no better basin (see the module docstring)."""


class Retargeter:
    """Stateful retargeter of one hand (warm start, filter, pinch state); not thread-safe."""

    def __init__(self, config, spec: HandSpec):
        # config: the RetargetConfig that builds this (not imported here: config.py imports this module)
        self.config = config
        self.spec = spec
        self.model = RobotKeypointModel(spec)
        self.operator_to_hand = np.array(config.operator_to_hand_rotation)
        self._identity_rotation = bool(np.array_equal(self.operator_to_hand, np.eye(3)))
        self._finger_scaling = np.array(config.finger_scaling)
        weights = np.array(config.finger_weights)
        if config.objective == "vector":
            self.objective = VectorObjective(self._finger_scaling, weights)
        elif config.objective == "finger":
            self.objective = FingerVectorObjective(self._finger_scaling, weights)
        else:
            self.objective = DexPilotObjective(
                self._finger_scaling, weights, pinch_distance_m=config.pinch_distance_m,
                release_distance_m=config.release_distance_m, pinch_target_m=config.pinch_target_m,
                finger_pair_target_m=config.finger_pair_target_m, pinch_weight=config.pinch_weight,
                finger_pair_weight=config.finger_pair_weight, wrist_weight=config.wrist_weight)
        self.solver = BoxLevenbergMarquardt(
            self.model, self.objective.origins, self.objective.tasks, max_iterations=config.max_iterations,
            tolerance_rad=config.tolerance_rad, cost_tolerance=config.cost_tolerance, damping=config.damping,
            regularization=config.regularization)
        self.filter = (LowPassFilter(config.filter_cutoff_hz, config.filter_rate_hz)
                       if config.filter_cutoff_hz is not None else None)
        self.initial_q = 0.5 * (spec.lower + spec.upper)
        """Cold-start joints (rad): the middle of the limits, away from the straight-finger singularity."""
        self.restart_poses = [self.initial_q] + [spec.lower + fraction * (spec.upper - spec.lower)
                                                  for fraction in (0.15, 0.85)]
        """Starts tried, in order, while a frame's error stays above ``restart_error_m`` (rad)."""
        self.flat_q = spec.clip(np.zeros(spec.n_joints))
        """The robot's flat hand (rad): every joint at zero (clipped into the limits)."""
        self._previous: np.ndarray | None = None
        self._reach_floor_m: float | None = None
        """Worst restart-vector error (m) of the last frame whose restarts were futile; None: restart as usual."""
        self.last_iterations = 0
        """Solver trial steps the last frame took."""
        self.last_cost = 0.0
        """Objective the last frame reached (m^2, weighted, with the regulariser)."""

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the warm start, the filter state and the pinch state (not the hand-scale calibration)."""
        self._previous = None
        self._reach_floor_m = None
        self.objective.reset()
        if self.filter is not None:
            self.filter.reset()

    @property
    def finger_scaling(self) -> np.ndarray:
        """Per-finger robot/human scale in use (from the config or the last calibration)."""
        return self._finger_scaling.copy()

    def set_finger_scaling(self, finger_scaling: np.ndarray) -> None:
        """Use ``finger_scaling`` (robot/human length ratio per finger, > 0) from the next frame on."""
        scaling = np.asarray(finger_scaling, dtype=float)
        if scaling.shape != (self.spec.n_fingers,) or not np.all(np.isfinite(scaling)) or np.any(scaling <= 0):
            raise ValueError(f"finger scaling must be {self.spec.n_fingers} positive finite values, got {scaling}")
        self._finger_scaling = scaling
        self.objective.set_finger_scaling(scaling)

    def calibrate_hand_scale(self, flat_hand_keypoints: np.ndarray) -> np.ndarray:
        """Set (and return) the per-finger scale that maps this operator's flat hand onto the robot's
        flat hand, per finger: robot length / human length, of the wrist-to-tip vector (objectives
        vector, dexpilot) or the base-to-tip vector (finger), as the objective scales its vectors."""
        human = self._to_hand_frame(check_keypoints(flat_hand_keypoints))
        robot = self.model.keypoints(self.flat_q)
        origins, tasks = self.objective.scale_origins, self.objective.scale_tasks
        human_length = np.linalg.norm(human[tasks] - human[origins], axis=1)
        robot_length = np.linalg.norm(robot[tasks] - robot[origins], axis=1)
        if np.any(human_length < 1e-3):
            short = [self.spec.finger_names[i] for i in np.flatnonzero(human_length < 1e-3)]
            raise ValueError(f"flat-hand keypoints put the {', '.join(short)} tip on the wrist; cannot calibrate")
        self.set_finger_scaling(robot_length / human_length)
        return self.finger_scaling

    def calibrated_config(self):
        """The config with the finger scaling in use (after ``calibrate_hand_scale``): save it with
        ``to_yaml`` to keep an operator's calibration."""
        return dataclasses.replace(self.config, finger_scaling=tuple(float(v) for v in self._finger_scaling))

    # ---------------------------------------------------------------- retarget
    def _to_hand_frame(self, keypoints: np.ndarray) -> np.ndarray:
        return keypoints if self._identity_rotation else keypoints @ self.operator_to_hand.T

    def retarget(self, keypoints: np.ndarray) -> np.ndarray:
        """Joints ``[n_joints]`` (rad, HandSpec order, inside the limits) for ``keypoints`` ``[21, 3]``
        (m, operator frame: the hand frame unless the config rotates). Raises ValueError for a wrong
        shape or NaN/inf keypoints, keeping the state as it was."""
        hand = self._to_hand_frame(check_keypoints(keypoints))
        targets, weights = self.objective.targets(hand)
        targets_base = targets @ self.model.palm_rotation.T          # vectors: hand frame -> URDF base frame
        previous = self.initial_q if self._previous is None else self._previous
        result = self.solver.solve(targets_base, weights, previous, previous)
        iterations = result.iterations
        restart = self.config.restart_error_m
        smallest_weight = weights[weights > 0].min()
        starts = self.restart_poses if self._previous is not None else self.restart_poses[1:]
        # Cheap bound first: no vector error can exceed sqrt(error_cost / smallest weight).
        worst = 0.0 if result.error_cost <= restart * restart * smallest_weight \
            else result.worst_error_m(self.objective.restart_vectors())
        floor = self._reach_floor_m
        if worst > restart and (floor is None or abs(worst - floor) > restart or self._previous is None):
            warm_cost = result.cost
            for start in starts:
                # A local minimum, typically on a joint bound (a finger folded the wrong way after a bad frame,
                # the thumb's other branch): try another start and keep whichever reaches the lower cost.
                other = self.solver.solve(targets_base, weights, start, previous)
                iterations += other.iterations
                if other.cost < result.cost:
                    result = other
                    worst = result.worst_error_m(self.objective.restart_vectors())
                    if worst <= restart:
                        break
            futile = result.cost > (1.0 - FUTILE_RESTART_GAIN) * warm_cost
            self._reach_floor_m = worst if futile and worst > restart else None
        q = result.q if np.isfinite(result.q).all() else previous
        self._previous = q
        self.last_iterations = iterations
        self.last_cost = result.cost
        out = self.filter(q) if self.filter is not None else q
        return self.spec.clip(out)

    def retarget_batch(self, keypoints: np.ndarray) -> np.ndarray:
        """``[N, 21, 3]`` -> ``[N, n_joints]``: the frames in order, each warm-started from the last
        (the same as N ``retarget`` calls)."""
        batch = check_keypoints(keypoints, batched=True)
        out = np.empty((len(batch), self.spec.n_joints))
        for i, frame in enumerate(batch):
            out[i] = self.retarget(frame)
        return out

    def vector_error(self, q: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
        """Per-vector error ``[K]`` (m) of joints ``q`` against the objective's targets for ``keypoints``,
        without touching the pinch state (vector objective: the targets, unweighted)."""
        hand = self._to_hand_frame(check_keypoints(keypoints))
        human = hand[self.objective.tasks] - hand[self.objective.origins]
        robot_points = self.model.keypoints(q)
        robot = robot_points[self.objective.tasks] - robot_points[self.objective.origins]
        return np.linalg.norm(robot - human * self.objective.vector_scaling[:, None], axis=1)
