"""Box-constrained damped Gauss-Newton (Levenberg-Marquardt) over keypoint vectors.

Minimises ``sum_k w_k |v_k(q) - t_k|^2 + mu |q - q_prev|^2`` over joints ``q`` (rad) inside the
joint limits, where ``v_k(q) = p_task_k(q) - p_origin_k(q)`` are robot keypoint vectors (m) from
Pinocchio forward kinematics and their analytic frame Jacobians. Each iteration solves the damped
normal equations on the free joints (a joint at a bound whose gradient pushes outward is held:
the active set), projects the step onto the box, and accepts it only if the cost falls (else the
damping grows tenfold). Every iterate is inside the limits, so the result always is.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.retarget.robot_keypoints import RobotKeypointModel

MAX_DAMPING = 1e6
"""Damping (m^2) beyond which no step can lower the cost: the solver stops."""


@dataclass
class SolveResult:
    q: np.ndarray              # joints, rad, HandSpec order, inside the limits
    iterations: int            # kinematics passes after the first one (one per trial step)
    cost: float                # weighted squared vector error plus regulariser, m^2


class BoxLevenbergMarquardt:
    """Solver for one objective's vector set (origins/tasks: keypoint indices)."""

    def __init__(self, model: RobotKeypointModel, origins: np.ndarray, tasks: np.ndarray, *, max_iterations: int,
                 tolerance_rad: float, damping: float, regularization: float):
        self.model = model
        self.lower = model.spec.lower
        self.upper = model.spec.upper
        used = sorted(set(int(i) for i in origins) | set(int(i) for i in tasks))
        slot = {keypoint: k for k, keypoint in enumerate(used)}
        self.frame_ids = [int(model.frame_ids[k]) for k in used]
        self.origin_slots = np.array([slot[int(i)] for i in origins])
        self.task_slots = np.array([slot[int(i)] for i in tasks])
        self.max_iterations = max_iterations
        self.tolerance_rad = tolerance_rad
        self.damping = damping
        self.regularization = regularization
        self._identity = np.eye(model.spec.n_joints)

    def _linearise(self, q, targets_base, sqrt_weights):
        positions, jacobians = self.model.kinematics.frame_positions_and_jacobians(q, self.frame_ids)
        residual = positions[self.task_slots] - positions[self.origin_slots] - targets_base
        jac = jacobians[self.task_slots] - jacobians[self.origin_slots]
        b = (residual * sqrt_weights[:, None]).reshape(-1)
        a = (jac * sqrt_weights[:, None, None]).reshape(b.size, -1)
        return a, b

    def solve(self, targets_base: np.ndarray, weights: np.ndarray, q_start: np.ndarray,
              q_previous: np.ndarray) -> SolveResult:
        """Solve from ``q_start`` (rad); targets ``[K, 3]`` (m) are in the URDF base frame."""
        lower, upper, mu = self.lower, self.upper, self.regularization
        sqrt_weights = np.sqrt(weights)
        q = np.minimum(np.maximum(q_start, lower), upper)
        a, b = self._linearise(q, targets_base, sqrt_weights)
        offset = q - q_previous
        cost = float(b @ b + mu * (offset @ offset))
        damping = self.damping
        iterations = 0
        while iterations < self.max_iterations and damping < MAX_DAMPING:
            gradient = a.T @ b + mu * offset
            hessian = a.T @ a
            blocked = ((q <= lower) & (gradient > 0.0)) | ((q >= upper) & (gradient < 0.0))
            free = ~blocked
            step = np.zeros_like(q)
            system = hessian[np.ix_(free, free)] + (mu + damping) * self._identity[:free.sum(), :free.sum()]
            try:
                step[free] = -np.linalg.solve(system, gradient[free])
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(step)):
                break
            q_trial = np.minimum(np.maximum(q + step, lower), upper)
            iterations += 1
            a_trial, b_trial = self._linearise(q_trial, targets_base, sqrt_weights)
            offset_trial = q_trial - q_previous
            cost_trial = float(b_trial @ b_trial + mu * (offset_trial @ offset_trial))
            if cost_trial <= cost:
                moved = float(np.max(np.abs(q_trial - q)))
                q, a, b, offset, cost = q_trial, a_trial, b_trial, offset_trial, cost_trial
                damping = max(damping / 3.0, self.damping)
                if moved < self.tolerance_rad:
                    break
            else:
                damping *= 10.0
        return SolveResult(q=q, iterations=iterations, cost=cost)
