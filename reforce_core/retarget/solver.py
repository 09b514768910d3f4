"""Box-constrained damped Gauss-Newton (Levenberg-Marquardt) over keypoint vectors.

Minimises ``sum_k w_k |v_k(q) - t_k|^2 + mu |q - q_prev|^2`` over joints ``q`` (rad) inside the
joint limits, where ``v_k(q) = p_task_k(q) - p_origin_k(q)`` are robot keypoint vectors (m) from
Pinocchio forward kinematics and their analytic frame Jacobians. Each iteration solves the damped
normal equations on the free joints (a joint at a bound whose gradient pushes outward is held:
the active set), projects the step onto the box, and accepts it only if the cost does not rise
(else the damping grows tenfold; after an accepted step it shrinks threefold, down to its floor).
Every iterate is inside the limits, so the result always is.

For speed the loop runs in Pinocchio's joint order (no remapping per iteration), keypoints on
links no joint moves (the wrist) enter as constants, and the residual and its Jacobian come from
one matrix product each with a signed selection matrix (+1 task, -1 origin) that carries the
square-root weights.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.linalg import _umath_linalg

from reforce_core.retarget.robot_keypoints import RobotKeypointModel

# numpy's own LAPACK gesv kernel, without np.linalg.solve's argument checks and error-state context
# (a third of the cost on a 12x12 system). The system here is symmetric positive definite (damping
# > 0), so the singular-matrix error it would skip cannot arise; a NaN step is caught below.
_solve_kernel = getattr(_umath_linalg, "solve1", None) or np.linalg.solve

MAX_DAMPING = 1e6
"""Damping (m^2) beyond which no step can lower the cost: the solver stops."""


@dataclass
class SolveResult:
    q: np.ndarray              # joints, rad, HandSpec order, inside the limits
    iterations: int            # trial steps (one kinematics pass each)
    cost: float                # weighted squared vector error plus regulariser, m^2
    error_cost: float          # the weighted squared vector error alone, m^2
    residual: np.ndarray       # weighted residual [3K] at q (sqrt(w_k) (v_k - t_k)), m
    weights: np.ndarray        # the vector weights w_k

    def worst_error_m(self, vectors: np.ndarray) -> float:
        """The largest vector error |v_k - t_k| (m) among the ``vectors`` (bool mask) of positive weight."""
        chosen = vectors & (self.weights > 0)
        squared = (self.residual * self.residual).reshape(-1, 3).sum(1)[chosen] / self.weights[chosen]
        return float(np.sqrt(squared.max())) if squared.size else 0.0


class BoxLevenbergMarquardt:
    """Solver for one objective's vector set (``origins`` / ``tasks``: keypoint indices, one per vector)."""

    def __init__(self, model: RobotKeypointModel, origins: np.ndarray, tasks: np.ndarray, *, max_iterations: int,
                 tolerance_rad: float, cost_tolerance: float, damping: float, regularization: float):
        self.model = model
        kinematics = model.kinematics
        self._spec_of_slot = kinematics.joints_in_pinocchio_order      # Pinocchio slot -> HandSpec index
        self._slot_of_spec = np.argsort(self._spec_of_slot)             # HandSpec index -> Pinocchio slot
        self.lower = model.spec.lower[self._spec_of_slot]
        self.upper = model.spec.upper[self._spec_of_slot]
        frames = kinematics.model.frames
        used = sorted(set(int(i) for i in origins) | set(int(i) for i in tasks))
        moving = [k for k in used if frames[model.frame_ids[k]].parentJoint != 0]
        fixed = [k for k in used if frames[model.frame_ids[k]].parentJoint == 0]
        self.frame_ids = [model.frame_ids[k] for k in moving]
        n_vectors = len(origins)
        self._select_moving = np.zeros((n_vectors, len(moving)))
        self._select_fixed = np.zeros((n_vectors, len(fixed)))
        for row, (origin, task) in enumerate(zip(origins, tasks)):
            for keypoint, sign in ((int(task), 1.0), (int(origin), -1.0)):
                if keypoint in moving:
                    self._select_moving[row, moving.index(keypoint)] += sign
                else:
                    self._select_fixed[row, fixed.index(keypoint)] += sign
        # Frames on the universe joint: their placement is their base-frame pose, whatever q. Their share
        # of each vector is a constant [K, 3] (zero for the wrist at the base origin).
        fixed_positions = np.array([frames[model.frame_ids[k]].placement.translation for k in fixed]).reshape(-1, 3)
        self._fixed_share = self._select_fixed @ fixed_positions
        self._has_fixed_share = bool(np.any(self._fixed_share != 0.0))
        self.max_iterations = max_iterations
        self.tolerance_rad = tolerance_rad
        self.cost_tolerance = cost_tolerance
        self.damping = damping
        self.regularization = regularization
        self._last_pass: tuple = (None, None)     # (q, (positions, jacobians)) of the last solution, Pinocchio order
        self._identity = np.eye(model.spec.n_joints)

    def solve(self, targets_base: np.ndarray, weights: np.ndarray, q_start: np.ndarray,
              q_previous: np.ndarray) -> SolveResult:
        """Solve from ``q_start`` (rad, HandSpec order) with the regulariser pulling toward
        ``q_previous``; targets ``[K, 3]`` (m) are in the URDF base frame.

        While the damping is near its floor (so a step is close to Gauss-Newton's), it stops when a
        step moves no joint more than ``tolerance_rad`` (an accepted one: ``10 * tolerance_rad``,
        the next would be about ten times smaller) or would lower the cost (the prediction
        ``gradient . step``, or the next decrease extrapolated from the last two accepted ones) by
        less than ``cost_tolerance`` of it. It also stops after ``max_iterations`` trial steps, or when the damping needed
        exceeds ``MAX_DAMPING``."""
        lower, upper, mu, tolerance = self.lower, self.upper, self.regularization, self.tolerance_rad
        cost_tolerance = self.cost_tolerance
        identity = self._identity
        regularizer = mu * identity
        kinematics = self.model.kinematics
        frame_ids, n_moving = self.frame_ids, len(self.frame_ids)
        sqrt_weights = np.sqrt(weights)[:, None]
        select = sqrt_weights * self._select_moving
        if self._has_fixed_share:
            targets_base = targets_base - self._fixed_share
        offset_targets = sqrt_weights * targets_base
        n_joints = lower.size

        def linearise(q, kinematics_pass=None):
            positions, jacobians = kinematics_pass or kinematics.frame_positions_and_jacobians(
                q, frame_ids, pinocchio_order=True)
            a = (select @ jacobians.reshape(n_moving, -1)).reshape(-1, n_joints)
            b = (select @ positions - offset_targets).reshape(-1)
            return a, b, (positions, jacobians)

        q_previous = q_previous[self._spec_of_slot]
        q = np.minimum(np.maximum(q_start[self._spec_of_slot], lower), upper)
        # A warm start from the last solution reuses that point's kinematics pass (only the targets changed).
        cached_q, cached_pass = self._last_pass
        warm = cached_q is not None and bool((q == cached_q).all())
        a, b, kinematics_pass = linearise(q, cached_pass if warm else None)
        offset = q - q_previous
        cost = float(b @ b + mu * (offset @ offset))
        damping = self.damping
        iterations = 0
        gradient = hessian = None
        rejected = False                               # the last trial step raised the cost
        last_decrease = 0.0                            # the previous accepted step's decrease (0: none yet)
        on_bound = True                                # some joint may sit on a bound (unknown at the start)
        while iterations < self.max_iterations and damping < MAX_DAMPING:
            if gradient is None:                       # after an accepted step (or at the start)
                gradient = a.T @ b + mu * offset
                hessian = a.T @ a + regularizer
                # Damping below this leaves the step close to Gauss-Newton's (curvature, m^2).
                gauss_newton_damping = max(10.0 * self.damping, 1e-3 * float(hessian.trace()) / n_joints)
                held = False
                if on_bound:
                    blocked = ((q <= lower) & (gradient > 0.0)) | ((q >= upper) & (gradient < 0.0))
                    held = bool(blocked.any())
                    if held:                           # hold the joints pushed against their bounds
                        gradient[blocked] = 0.0
                        hessian[blocked, :] = 0.0
                        hessian[:, blocked] = 0.0
                        hessian[blocked, blocked] = 1.0
            step = _solve_kernel(hessian + damping * identity, gradient)
            # Gauss-Newton's predicted decrease of the cost is gradient . step: when even that is below
            # the tolerance, the point is converged and the trial pass is not worth its kinematics.
            near_gauss_newton = damping <= gauss_newton_damping   # a heavily damped step predicts too little
            if near_gauss_newton and gradient @ step <= cost_tolerance * cost:
                break
            q_free = q - step
            q_trial = np.minimum(np.maximum(q_free, lower), upper)
            moved = float(np.abs(q_trial - q).max())
            if not moved >= tolerance:
                # Converged (or a NaN step: keep q). A tiny step under heavy damping is no proof, unless the
                # larger step of a lower damping has just failed.
                if near_gauss_newton or moved != moved or rejected:
                    break
                damping = max(damping / 10.0, self.damping)
                continue
            iterations += 1
            a_trial, b_trial, pass_trial = linearise(q_trial)
            offset_trial = q_trial - q_previous
            cost_trial = float(b_trial @ b_trial + mu * (offset_trial @ offset_trial))
            if cost_trial <= cost:
                decrease = cost - cost_trial
                q, a, b, offset, cost = q_trial, a_trial, b_trial, offset_trial, cost_trial
                kinematics_pass = pass_trial
                # A joint is on a bound if the projection put it there or it was held there.
                on_bound = held or bool((q_free != q_trial).any())
                rejected = False
                damping = max(damping / 3.0, self.damping)
                gradient = None
                if near_gauss_newton:
                    # The next decrease, extrapolated from the rate of the last two (linear convergence at
                    # worst), would be below the tolerance: stop without paying for another solve.
                    # Only from a warm start (a small change since the last frame); far from the answer the
                    # rate is no guide.
                    extrapolated = decrease * decrease / last_decrease if warm and last_decrease > 0.0 else decrease
                    if moved < 10.0 * tolerance or extrapolated <= cost_tolerance * (cost + decrease):
                        break
                    last_decrease = decrease
                else:
                    last_decrease = 0.0
            else:
                rejected = True
                damping *= 10.0
        self._last_pass = (q, kinematics_pass)
        return SolveResult(q=q[self._slot_of_spec], iterations=iterations, cost=cost, error_cost=float(b @ b),
                           residual=b, weights=weights)
