"""The controllers the paper's is compared with, and our improvement on it.

- ``decoupled``: the classic Raibert–Craig hybrid controller: a selection matrix
  S splits each node's directions into position-controlled (S) and
  force-controlled (I − S) ones. It cannot track position and force along the
  same direction, which is the paper's argument for eq. (6).
- ``length``: pure position control through inverse kinematics: every member
  follows the lengths of the desired pose; a grasp squeezes only through a
  commanded penetration into the object.
- ``vtt-plus``: the paper's law plus (1) integral action on the task-space
  position error, clamped and frozen while a member is at its limit
  (anti-windup), which removes the steady error that friction, the dead zone
  and the object's weight leave behind a pure stiffness; (2) feed-forward of
  the trajectory's velocity through the rigidity matrix (L̇_des = J Ṗ_des)
  to the member loops, so that a friction-bound actuator moves with the
  reference instead of after a position error has built up; (3) member force
  distribution by bounded least squares (:func:`bounded_least_squares`), which
  keeps every member inside its limits while meeting the commanded node forces
  as closely as they allow, instead of shrinking the whole command; (4) the
  modules' dead-zone compensation switched on (see ``module_settings``): a force
  correction is lifted so that the drive moves, to the drive's load threshold plus the
  proportional term where the load binds, else to one break-away pulse; one that
  already moves it is left alone (:func:`vttmod.member_loop.dead_zone_compensation`);
  (5) each module's load cell read where the robot's assembly puts it, at one end of
  a member with mass (``ControllerConfig.load_cell_nodes``, by default the backend's
  record): eq. (4) takes the force in the member's middle, and a cell at an end reads
  m g / 2 times the member's slope off it, several newtons on a sloping leg; (6) each
  member's length as its counter's less its shortening under the measured force
  (F / the member's stiffness, from the first tick's), which the counters cannot see:
  they count the band fed into the column (1.5 mm at 30 N), so the paper's forward
  kinematics puts a node pushing on a bench or squeezing an object millimetres ahead of
  where it is, and eq. (6)'s position term then takes newtons off the push.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import lsq_linear

from vtt.control.config import ControllerConfig
from vtt.control.hybrid import TrussController, commanded_node_force
from vtt.control.reference import Reference
from vtt.core.signals import Command, ModuleSettings
from vtt.truss.kinematics import cholesky_inverse_factor
from vtt.truss.model import Truss
from vtt.truss.statics import GRAM_CONDITION_LIMIT

#: Relative Tikhonov weight in the bounded least squares: picks the smallest
#: member forces among equally good ones (the pyramid's self-stress), like the
#: pseudo-inverse, without changing a determinate solution measurably.
BOUNDED_LSQ_REGULARISATION = 1e-6

#: A member force this close to a limit counts as at it (np.isclose's tolerances).
LIMIT_RTOL, LIMIT_ATOL = 1e-5, 1e-8


def regularised_pseudo_inverse(B: np.ndarray, eps: float) -> np.ndarray:
    """``R`` such that ``x = R b`` minimises ``‖B x − b‖² + eps² ‖x‖²``, shape of ``Bᵀ``.

    ``Bᵀ (B Bᵀ + eps² I)⁻¹``, or with fewer columns than rows the same matrix as
    ``(Bᵀ B + eps² I)⁻¹ Bᵀ``: through the smaller Gram matrix, by Cholesky where it
    is well conditioned (:data:`~vtt.truss.statics.GRAM_CONDITION_LIMIT`); else the
    pseudo-inverse of the stacked ``[B; eps I]`` (singular value decomposition).
    """
    rows, columns = B.shape
    if B.size == 0:
        return np.zeros((columns, rows))
    wide = rows <= columns
    G = B @ B.T if wide else B.T @ B
    G.flat[:: G.shape[0] + 1] += eps * eps
    C_inv = cholesky_inverse_factor(G, GRAM_CONDITION_LIMIT)
    if C_inv is None:
        return np.linalg.pinv(np.vstack([B, eps * np.eye(columns)]))[:, :rows]
    G_inv = C_inv.T @ C_inv
    return B.T @ G_inv if wide else G_inv @ B.T


def bounded_least_squares(
    B: np.ndarray,
    b: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    eps: float,
    unconstrained: np.ndarray | None = None,
    max_iterations: int | None = None,
) -> np.ndarray:
    """The minimiser of ``‖B x − b‖² + eps² ‖x‖²`` over ``lo ≤ x ≤ hi``, by a primal active set.

    The problem ``scipy.optimize.lsq_linear`` solves for ``A = [B; eps I]`` and
    ``[b; 0]``; with ``eps > 0`` it is strictly convex, its minimiser unique.
    Start: the unconstrained minimiser (``unconstrained``: its operator, see
    :func:`regularised_pseudo_inverse`, if known), which is the answer when it
    lies in the box, else clipped into it. Each iteration minimises over the
    coordinates not held at a bound; a step that would leave the box stops at
    the first bound it meets, which then holds that coordinate. At a minimiser
    of the current face, a held coordinate whose bound holds it the wrong way
    (the gradient has the wrong sign there: moving inwards would lower the
    objective) is released. The objective falls at each release, so no set of
    held coordinates comes back and the method ends, here in a few iterations.
    Should round-off make it cycle, after ``max_iterations`` (default 10 per
    coordinate) scipy's BVLS solves the problem instead.
    """
    R = regularised_pseudo_inverse(B, eps) if unconstrained is None else unconstrained
    x = R @ b
    bounds = list(zip(lo.tolist(), hi.tolist(), strict=True))
    if all(low <= v <= high for v, (low, high) in zip(x.tolist(), bounds, strict=True)):
        return x
    m = x.size
    x = np.clip(x, lo, hi)
    held = (x <= lo) | (x >= hi)
    releasable = lo < hi
    # gradient entries below this are round-off: |B|(|B| |x| + |b|) times a few ulps
    norm = float(np.linalg.norm(B))
    tolerance = 1e-15 * norm * (norm * float(np.abs(x).max()) + float(np.abs(b).max()))
    for _ in range(10 * m if max_iterations is None else max_iterations):
        target = x.copy()
        free = ~held
        if free.any():
            rhs = b - B[:, held] @ x[held]
            target[free] = regularised_pseudo_inverse(B[:, free], eps) @ rhs
        # the longest step towards the target that stays in the box, and the bound it meets
        alpha, blocking = 1.0, -1
        for i in np.flatnonzero(free).tolist():
            low, high = bounds[i]
            if low <= target[i] <= high:
                continue
            bound = high if target[i] > high else low
            fraction = (bound - x[i]) / (target[i] - x[i])
            if fraction < alpha:
                alpha, blocking = fraction, i
        x += alpha * (target - x)
        if blocking >= 0:
            low, high = bounds[blocking]
            x[blocking] = high if target[blocking] > high else low
            held[blocking] = True
            continue
        gradient = B.T @ (B @ x - b) + eps * eps * x  # half the objective's gradient
        wrong = held & releasable & np.where(x <= lo, gradient < -tolerance, gradient > tolerance)
        if not wrong.any():
            return np.clip(x, lo, hi)  # the last step may pass a bound by round-off
        held[int(np.argmax(np.where(wrong, np.abs(gradient), -1.0)))] = False
    A = np.vstack([B, eps * np.eye(m)])
    solution = lsq_linear(A, np.concatenate([b, np.zeros(m)]), bounds=(lo, hi), method="bvls")
    return np.clip(solution.x, lo, hi)


class DecoupledController(TrussController):
    """Raibert–Craig hybrid control with per-node selection matrices."""

    name = "decoupled"

    def __init__(self, truss: Truss, config: ControllerConfig) -> None:
        super().__init__(truss, config)
        eye = np.eye(3)
        self._selection = np.array(
            [config.position_axes.get(n, eye) for n in config.controlled_nodes]
        )
        self._complement = eye - self._selection

    def node_force_commands(self, P, measured, P_des, F_des, dt):
        position_part = (P_des - P) @ self.config.k_pos.T  # k_pos (P_des − P) at each node
        force_part = F_des + self.config.k_force * (F_des - measured)
        # S (position part) + (I − S) (force part), one 3×3 pair per node
        out = self._selection @ position_part[:, :, None]
        out += self._complement @ force_part[:, :, None]
        return out[:, :, 0]


class LengthController(TrussController):
    """Pure position control: every member follows the inverse kinematics of the reference."""

    name = "length"

    def __init__(self, truss: Truss, config: ControllerConfig, grasp_nodes=None) -> None:
        super().__init__(truss, config)
        self._grasp = tuple(grasp_nodes or ())

    def step(self, observation, reference, dt) -> Command:
        if not isinstance(reference, Reference) or not reference.is_finite():
            return self._hold("invalid reference")
        positions = dict(reference.positions)
        if len(self._grasp) == 2 and all(n in positions for n in self._grasp):
            g1, g2 = (np.asarray(positions[n], float) for n in self._grasp)
            axis = (g2 - g1) / np.linalg.norm(g2 - g1)
            d = self.config.length_squeeze
            positions[self._grasp[0]] = g1 + d * axis
            positions[self._grasp[1]] = g2 - d * axis
        forced = Reference(positions, {}, {}, reference.lengths, length_control=True)
        return super().step(observation, forced, dt)


class VttPlusController(TrussController):
    """The paper's law with integral action, velocity feed-forward and bounded distribution."""

    name = "vtt-plus"
    reads_cell_ends = True
    counts_loaded_lengths = True

    def __init__(self, truss: Truss, config: ControllerConfig) -> None:
        super().__init__(truss, config)

        def near(bound: float, inwards: float) -> float:
            """Where np.isclose(force, bound) starts, coming from inside the limits."""
            if not math.isfinite(bound):
                return bound
            return bound + inwards * (LIMIT_ATOL + LIMIT_RTOL * abs(bound))

        self._near_limits = [
            (near(lo, 1.0), near(hi, -1.0)) for lo, hi in self._force_limits.tolist()
        ]

    def reset(self) -> None:
        super().reset()
        self._integral = np.zeros((len(self.config.controlled_nodes), 3))
        self._pending = np.zeros_like(self._integral)

    def node_force_commands(self, P, measured, P_des, F_des, dt):
        if self.config.k_int.any():  # (off by default: the integral stays zero)
            limit = self.config.integral_limit
            step = np.dot(P_des - P, self.config.k_int.T) * dt  # k_int (P_des − P) dt
            self._pending = np.minimum(np.maximum(self._integral + step, -limit), limit)
        return commanded_node_force(F_des, P_des, P, self.config.k_pos) + self._integral

    def after_step(self, scale: float) -> None:
        # Anti-windup: the integral only advances while no member is at its limit.
        if scale >= 1.0:
            self._integral = self._pending.copy()

    def distribute(self, F_cmd, pose):
        self._check_members()
        B = pose.statics.matrix
        eps = BOUNDED_LSQ_REGULARISATION
        unconstrained = pose.extra.get(self.name)  # the solution operator, once per pose
        if unconstrained is None:
            unconstrained = pose.extra[self.name] = regularised_pseudo_inverse(B, eps)
        b = (F_cmd - self._compensated).reshape(-1)
        lo, hi = self._force_limits.T
        forces = bounded_least_squares(B, b, lo, hi, eps, unconstrained)
        if not any(
            f <= low or f >= high
            for f, (low, high) in zip(forces.tolist(), self._near_limits, strict=True)
        ):
            return self._force_members, forces, 1.0
        # At a limit: report the fraction of the command along itself that is met.
        achieved = float(b @ (B @ forces)) / max(float(b @ b), 1e-12)
        return self._force_members, forces, float(np.clip(achieved, 0.0, 1.0 - 1e-9))

    def member_rates(self, pose, reference: Reference) -> np.ndarray:
        if not self.config.velocity_feedforward or not reference.velocities:
            return self._no_rates
        V = np.zeros(3 * self.truss.num_nodes)
        for name, v in reference.velocities.items():
            k = self.truss.node_index(name)
            V[3 * k : 3 * k + 3] = v
        J = pose.extra.get("rates")  # the force-controlled members' rows of J, once per pose
        if J is None:
            self._check_members()
            J = pose.extra["rates"] = pose.statics.rigidity_rows()
        return J @ V  # eq. (3): L̇_des = J Ṗ_des

    def module_settings(self) -> ModuleSettings:
        """Module-side settings this controller relies on: dead-zone compensation."""
        return ModuleSettings(dead_zone_compensation=True)
