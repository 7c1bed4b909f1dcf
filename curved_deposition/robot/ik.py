# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7a: inverse kinematics of the nozzle along the path (Pinocchio, damped least squares).

The task has five rows: the nozzle tip position (3) and the nozzle axis direction (2, the
angular error about the nozzle frame's x and y axes). Rotation about the nozzle axis is free;
the null space of the task pulls the IK variables towards the robot's seed (rest) posture,
which keeps the free rotation from winding up and away from the joint limits. Every solve has
an iteration cap, tolerances and joint-limit clamping, and says whether it converged.

Along a path the solver is warm-started point to point. For speed it solves every ``stride``-th
point, interpolates the configurations in between with a cubic spline, verifies each of those
by forward kinematics and re-solves only the ones out of tolerance. A target that does not
converge from the previous configuration is approached in halved steps (continuation), which
keeps the solution on the same branch; a joint jump above the configured step still fails.
"""

from dataclasses import dataclass
import math
import time
from typing import Callable, Optional, Tuple

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline
from scipy.linalg import lapack

from curved_deposition.errors import PlanError
from curved_deposition.geometry.frames import mm_to_m
from curved_deposition.robot.model import Robot

MAX_UPDATE = 0.25          # largest change of any IK variable in one DLS iteration
BISECTIONS = 4             # continuation depth: targets are split into up to 2^4 steps
FAILURES_WITH_CONTINUATION = 3  # after this many unreachable points, solve the rest directly
FAILURES_TO_GIVE_UP = 20   # ... and after this many, stop re-solving the batch's failures
SOLVE_TIGHTER = 0.01       # solves stop at this fraction of the tolerances, so that the
#                            interpolation between strided solutions starts from exact values
ANCHOR_SPAN_M = 0.012      # anchors at least every 12 mm of tip travel ...
ANCHOR_SPAN_RAD = math.radians(10.0)  # ... or 10 deg of nozzle axis turn
APPROACH_STEP_M = 0.01     # continuation step from the seed pose to the first point
APPROACH_STEP_RAD = math.radians(5.0)


@dataclass(frozen=True)
class IKSettings:
    """Solver settings (SI units) from a robot config."""

    max_iterations: int
    position_tolerance: float     # m
    axis_tolerance: float         # rad
    damping: float
    null_gain: float
    stride: int

    @classmethod
    def of(cls, robot: Robot) -> 'IKSettings':
        """Return the settings of ``robot.config``."""
        c = robot.config
        return cls(c.ik_max_iterations, float(mm_to_m(c.ik_position_tolerance_mm)),
                   math.radians(c.ik_axis_tolerance_deg), c.ik_damping, c.ik_null_gain,
                   max(1, c.ik_stride))


@dataclass(frozen=True)
class PathIK:
    """IK of every path point.

    q : (n, nq) IK variables; position_error : (n,) m; axis_error : (n,) rad
    converged : (n,) bool; anchors : points tracked one by one; seconds : wall time
    """

    q: np.ndarray
    position_error: np.ndarray
    axis_error: np.ndarray
    converged: np.ndarray
    anchors: int
    seconds: float


class Solver:
    """Damped least squares IK on nozzle position + axis for one robot."""

    def __init__(self, robot: Robot, settings: Optional[IKSettings] = None):
        self.robot = robot
        self.settings = settings or IKSettings.of(robot)
        self.model, self.data, self.frame = robot.model, robot.data, robot.nozzle_id
        self.lower, self.upper = robot.ik_lower, robot.ik_upper
        self.rest = robot.seed.copy()
        c = robot.config
        self.max_step = np.where(robot.ik_revolute, c.ik_max_joint_step_rad, c.ik_max_joint_step_m)
        self._failures = 0

    def solve(self, q: np.ndarray, position: np.ndarray,
              direction: np.ndarray) -> Tuple[np.ndarray, bool]:
        """Solve one target from q: tip position (3,) m and nozzle z direction (3,), world.

        The scalar twin of :meth:`solve_batch` (same iteration, same stopping rule) for the
        sequential anchors, where a batch of one costs several times more. Returns the
        configuration reached and whether it is within the tolerances.
        """
        s = self.settings
        model, data, frame = self.model, self.data, self.frame
        tight_p2, tight_a = (SOLVE_TIGHTER * s.position_tolerance) ** 2, \
            SOLVE_TIGHTER * s.axis_tolerance
        damping2 = s.damping ** 2 * np.eye(5)
        q = q.copy()
        within = False
        for iteration in range(s.max_iterations + 1):
            pin.computeJointJacobians(model, data, q)
            placement = pin.updateFramePlacement(model, data, frame)
            rotation = placement.rotation
            local_p = (position - placement.translation) @ rotation
            local_d = direction @ rotation
            sine = math.hypot(local_d[0], local_d[1])
            angle = math.atan2(sine, local_d[2])
            distance2 = float(local_p @ local_p)
            within = distance2 < s.position_tolerance ** 2 and angle < s.axis_tolerance
            if iteration == s.max_iterations or (distance2 < tight_p2 and angle < tight_a):
                break
            gain = angle / sine if sine > 1e-12 else 0.0
            error = np.array([local_p[0], local_p[1], local_p[2], -local_d[1] * gain,
                              local_d[0] * gain + (math.pi if sine <= 1e-12 and
                                                   local_d[2] < 0.0 else 0.0)])
            jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL)[:5]
            bias = 0.0 if within else s.null_gain * (self.rest - q)
            rhs = error - jac @ bias if not within else error
            step = bias + jac.T @ lapack.dposv(jac @ jac.T + damping2, rhs)[1]
            largest = np.abs(step).max()
            if largest > MAX_UPDATE:
                step *= MAX_UPDATE / largest
            q = np.clip(q + step, self.lower, self.upper)
        return q, within

    def solve_batch(self, q: np.ndarray, positions: np.ndarray,
                    directions: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Solve k independent targets at once from q (k, nq); positions, directions (k, 3).

        Iterates until SOLVE_TIGHTER x the tolerances; the null-space pull to the rest posture
        acts only while a target is outside the tolerances (damping lets it leak into the
        task). Returns the configurations (k, nq) and which are within the tolerances (k,).
        """
        s = self.settings
        q = np.array(q, dtype=float)
        within = np.zeros(len(q), dtype=bool)
        active = np.arange(len(q))
        damping2 = s.damping ** 2 * np.eye(5)
        for iteration in range(s.max_iterations + 1):
            qa = q[active]
            rotations, tips, jac = self._frames_and_jacobians(qa)
            local_p = np.einsum('kji,kj->ki', rotations, positions[active] - tips)
            local_d = np.einsum('kji,kj->ki', rotations, directions[active])
            sine = np.hypot(local_d[:, 0], local_d[:, 1])
            angle = np.arctan2(sine, local_d[:, 2])
            distance2 = np.einsum('ki,ki->k', local_p, local_p)
            inside = (distance2 < s.position_tolerance ** 2) & (angle < s.axis_tolerance)
            within[active] = inside
            done = inside & (distance2 < (SOLVE_TIGHTER * s.position_tolerance) ** 2) & \
                (angle < SOLVE_TIGHTER * s.axis_tolerance)
            if iteration == s.max_iterations or done.all():
                break
            keep = ~done
            active, qa, jac = active[keep], qa[keep], jac[keep]
            local_p, local_d = local_p[keep], local_d[keep]
            sine, angle, inside = sine[keep], angle[keep], inside[keep]
            gain = np.divide(angle, sine, out=np.zeros_like(angle), where=sine > 1e-12)
            error = np.column_stack([local_p, -local_d[:, 1] * gain, local_d[:, 0] * gain])
            error[:, 4] += np.where((sine <= 1e-12) & (local_d[:, 2] < 0.0), np.pi, 0.0)
            bias = s.null_gain * (self.rest - qa) * ~inside[:, None]
            lhs = jac @ np.swapaxes(jac, 1, 2) + damping2
            rhs = error - np.einsum('kij,kj->ki', jac, bias)
            solved = np.linalg.solve(lhs, rhs[..., None])[..., 0]
            step = bias + np.einsum('kji,kj->ki', jac, solved)
            largest = np.abs(step).max(axis=1, keepdims=True)
            step *= np.minimum(1.0, MAX_UPDATE / np.maximum(largest, 1e-300))
            q[active] = np.clip(qa + step, self.lower, self.upper)
        return q, within

    def _frames_and_jacobians(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nozzle rotations (k, 3, 3), tips (k, 3) and task Jacobians (k, 5, nq), LOCAL frame."""
        model, data, frame = self.model, self.data, self.frame
        k = len(q)
        rotations, tips = np.empty((k, 3, 3)), np.empty((k, 3))
        jac = np.empty((k, 6, model.nv))
        for i in range(k):
            pin.computeJointJacobians(model, data, q[i])
            placement = pin.updateFramePlacement(model, data, frame)
            rotations[i], tips[i] = placement.rotation, placement.translation
            jac[i] = pin.getFrameJacobian(model, data, frame, pin.LOCAL)
        return rotations, tips, jac[:, :5]

    def errors(self, q: np.ndarray, positions: np.ndarray,
               directions: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return tip distances (n,) m and axis angles (n,) rad to the targets of q (n, nq)."""
        rotations, tips = self.robot.nozzle_frames(q)
        return position_axis_errors(rotations, tips, positions, directions)

    def track(self, q: np.ndarray, start: Tuple[np.ndarray, np.ndarray],
              target: Tuple[np.ndarray, np.ndarray], depth: int = 0) -> Tuple[np.ndarray, bool]:
        """Move from q (solution of ``start``) to ``target``, both (position, direction).

        Solves directly; if that fails or lands on another branch (a joint jumps more than its
        max step), solves the midpoint first and recurses.
        """
        q_new, ok = self.solve(q, *target)
        if (ok and not self.jumps(q, q_new)) or depth >= BISECTIONS:
            return q_new, ok
        middle = blend(start, target, 0.5)
        q_mid, _ = self.track(q, start, middle, depth + 1)
        return self.track(q_mid, middle, target, depth + 1)

    def approach(self, position: np.ndarray, direction: np.ndarray) -> Tuple[np.ndarray, bool]:
        """Solve the first path point from the seed, walking there from the seed's nozzle pose.

        The walk keeps the branch (elbow, wrist) of the seed posture; it stops where a step
        fails (the point is then out of reach from the seed).
        """
        rotations, tips = self.robot.nozzle_frames(self.rest)
        start = (tips[0], rotations[0][:, 2])
        distance = np.linalg.norm(position - start[0])
        turn = math.acos(max(-1.0, min(1.0, float(direction @ start[1]))))
        steps = max(1, int(math.ceil(max(distance / APPROACH_STEP_M, turn / APPROACH_STEP_RAD))))
        q = self.rest.copy()
        previous = start
        for k in range(1, steps + 1):
            target = blend(start, (position, direction), k / steps)
            q, ok = self.track(q, previous, target)
            if not ok:
                return q, False
            previous = target
        return q, True

    def reaches(self, positions: np.ndarray, directions: np.ndarray) -> bool:
        """Tell whether the targets (k, 3), walked in order from the seed, are all reachable.

        Stops at the first failure: a cheap screen for placements.
        """
        q, ok = self.approach(positions[0], directions[0])
        solutions = [q]
        for k in range(1, len(positions)):
            if not ok:
                return False
            q, ok = self.track(q, (positions[k - 1], directions[k - 1]),
                               (positions[k], directions[k]))
            solutions.append(q)
        return ok and not self.robot.limit_problems(np.array(solutions))

    def solve_path(self, positions: np.ndarray, directions: np.ndarray, q_start: np.ndarray,
                   progress: Optional[Callable[[float], None]] = None) -> PathIK:
        """IK of every path point, warm-started from q_start (a solution of point 0).

        positions : (n, 3) m, world; directions : (n, 3) unit nozzle z axes, world
        Anchor points (every ``stride``-th, closer where the path turns, see
        :func:`anchor_indices`) are tracked one from the other; the points between start from
        the cubic interpolation of the anchors and are solved together in one batch; any that
        fails there, or jumps from its predecessor, is tracked from its predecessor (until
        FAILURES_TO_GIVE_UP points have failed: the rest then stay as the batch left them).
        """
        begin = time.perf_counter()
        n = len(positions)
        anchors = anchor_indices(positions, directions, self.settings.stride)
        q = np.empty((n, self.model.nq))
        q[0] = q_start
        self._failures = 0
        report = max(1, len(anchors) // 50)
        for k in range(1, len(anchors)):
            self._follow(q, anchors[k - 1], anchors[k], positions, directions)
            if progress is not None and k % report == 0:
                progress(0.9 * k / len(anchors))
        between = np.setdiff1d(np.arange(n), anchors)
        start = np.clip(interpolate(anchors, q[anchors], between), self.lower, self.upper)
        q[between], ok = self.solve_batch(start, positions[between], directions[between])
        for i in between[~ok].tolist():
            self._follow(q, i - 1, i, positions, directions, retry=True)
        self._mend_jumps(q, positions, directions)
        position_error, axis_error = self.errors(q, positions, directions)
        if progress is not None:
            progress(1.0)
        s = self.settings
        converged = (position_error < s.position_tolerance) & (axis_error < s.axis_tolerance)
        return PathIK(q=q, position_error=position_error, axis_error=axis_error,
                      converged=converged, anchors=len(anchors),
                      seconds=time.perf_counter() - begin)

    def jumps(self, q: np.ndarray, q_new: np.ndarray) -> bool:
        """Tell whether any joint moves more than its max step from q to q_new (a branch flip)."""
        return bool(np.any(np.abs(q_new - q) > self.max_step))

    def _mend_jumps(self, q: np.ndarray, positions: np.ndarray, directions: np.ndarray) -> None:
        """Track again every point that jumps from its predecessor, and on while the next does.

        A batch or anchor solution on another branch (a wrist flip) drags the points after it
        along: each is tracked from its mended predecessor until they agree again.
        """
        starts = np.flatnonzero(np.any(np.abs(np.diff(q, axis=0)) > self.max_step, axis=1)) + 1
        for i in starts.tolist():
            while i < len(q) and self.jumps(q[i - 1], q[i]) and \
                    self._failures < FAILURES_TO_GIVE_UP:
                self._follow(q, i - 1, i, positions, directions, retry=True)
                i += 1

    def _follow(self, q: np.ndarray, i: int, j: int, positions: np.ndarray,
                directions: np.ndarray, retry: bool = False) -> None:
        """Set q[j] by tracking from q[i]; continuation only for the first few failures.

        A ``retry`` (of a batch result) is skipped once the path has clearly failed.
        """
        if retry and self._failures >= FAILURES_TO_GIVE_UP:
            return
        depth = BISECTIONS if self._failures >= FAILURES_WITH_CONTINUATION else 0
        q[j], ok = self.track(q[i], (positions[i], directions[i]),
                              (positions[j], directions[j]), depth)
        self._failures += not ok


def position_axis_errors(rotations: np.ndarray, tips: np.ndarray, positions: np.ndarray,
                         directions: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return tip-to-target distances (n,) and z-axis-to-direction angles (n,) rad.

    rotations : (n, 3, 3); tips, positions, directions : (n, 3)
    """
    position_error = np.linalg.norm(tips - positions, axis=1)
    cosine = np.einsum('ni,ni->n', rotations[:, :, 2], directions)
    sine = np.linalg.norm(np.cross(rotations[:, :, 2], directions), axis=1)
    return position_error, np.arctan2(sine, cosine)


def blend(start: Tuple[np.ndarray, np.ndarray], end: Tuple[np.ndarray, np.ndarray],
          fraction: float) -> Tuple[np.ndarray, np.ndarray]:
    """Target between two (position, direction) targets: linear position, slerp direction."""
    position = (1.0 - fraction) * start[0] + fraction * end[0]
    a, b = start[1], end[1]
    angle = math.acos(max(-1.0, min(1.0, float(a @ b))))
    if angle < 1e-9:
        return position, b.copy()
    if math.pi - angle < 1e-6:
        raise PlanError('consecutive nozzle axes point opposite ways: no turn between them is '
                        'defined; the path must turn the nozzle gradually')
    direction = (math.sin((1 - fraction) * angle) * a + math.sin(fraction * angle) * b) / \
        math.sin(angle)
    return position, direction / np.linalg.norm(direction)


def anchor_indices(positions: np.ndarray, directions: np.ndarray, stride: int) -> np.ndarray:
    """Return the indices of the points solved one by one (the anchors).

    Every ``stride``-th point and the last, and one each ANCHOR_SPAN_M of tip travel or
    ANCHOR_SPAN_RAD of axis turn, so that the interpolation between anchors starts the batch
    near its solutions.
    """
    n = len(positions)
    travel = np.linalg.norm(np.diff(positions, axis=0), axis=1) / ANCHOR_SPAN_M
    cosine = np.clip(np.einsum('ni,ni->n', directions[1:], directions[:-1]), -1.0, 1.0)
    turn = np.arccos(cosine) / ANCHOR_SPAN_RAD
    budget = np.floor(np.concatenate([[0.0], np.cumsum(travel + turn)]))
    turns = np.flatnonzero(np.diff(budget) > 0) + 1
    return np.unique(np.concatenate([np.arange(0, n, stride), turns, [n - 1]]))


def interpolate(known: np.ndarray, values: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Cubic (linear for fewer than 4 knots) interpolation over point indices."""
    if len(wanted) == 0:
        return np.empty((0, values.shape[1]))
    if len(known) < 4:
        return np.stack([np.interp(wanted, known, v) for v in values.T], axis=1)
    return CubicSpline(known, values, axis=0)(wanted)
