"""Forward and inverse kinematics of a serial arm described by an ArmConfig (URDF-like revolute joints).

Each joint i has a fixed origin (xyz, rpy) in its parent frame and turns about its own `axis`; the tip
(fingertip frame, +z = the finger's pointing direction) is fixed in the last link. Forward kinematics is
vectorised over many joint vectors because detection evaluates it at every IMU sample.
Inverse kinematics constrains the tip position and the finger direction (5 constraints; roll about the
finger is free): Gauss-Newton from the caller's q0 (successive targets along a path), then Levenberg-
Marquardt clipped to the joint limits from seeded starts, then a bounded least-squares polish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from hapticli.config.arm import ArmConfig
from hapticli.errors import HapticliError
from hapticli.kinematics.memo import per_object
from hapticli.kinematics.rotations import cross3, dot3, matvec3, rpy_matrix, skew

# Length that turns the finger-direction error (unitless) into metres in the IK residual: 1 rad of
# direction error weighs like 0.1 m of position error, about the size of the arms' last links.
DIRECTION_WEIGHT = 0.1
# random joint vectors screened by their tip error to pick the IK restarts from
SCREENED_STARTS = 512
NEWTON_STEPS = 12  # Gauss-Newton steps tried from q0 before the other starts
LM_STEPS = 40  # clipped Levenberg-Marquardt steps per start
# Null-space limit avoidance on a warm-started solve (rad of gain per unit of the cost gradient, and the
# largest such step per call): small against the path's own steps, so successive solutions stay close.
NULL_GAIN = 0.01
NULL_STEP = 0.02


class Unreachable(HapticliError):
    """No joint vector within the limits puts the fingertip at the target with the wanted direction."""


@dataclass(frozen=True)
class _Chain:
    """Fixed transforms of an arm, precomputed once: origins as (J,3,3)/(J,3), the tip as (3,3)/(3,)."""

    origin_R: np.ndarray
    origin_p: np.ndarray
    axes: np.ndarray
    K: np.ndarray  # (J,3,3) cross-product matrices of the axes, and their squares, for Rodrigues
    K2: np.ndarray
    tip_R: np.ndarray
    tip_p: np.ndarray

    @property
    def walk(self) -> tuple[np.ndarray, ...]:
        """What the compiled walk needs, in its order: origin rotations and positions, K, K^2, the tip."""
        return self.origin_R, self.origin_p, self.K, self.K2, self.tip_R, self.tip_p


@per_object
def _chain(arm: ArmConfig) -> _Chain:
    """The arm's fixed transforms, built once per ArmConfig object."""
    axes = np.stack([j.axis for j in arm.joints])
    K = skew(axes)
    return _Chain(
        origin_R=np.stack([rpy_matrix(j.origin_rpy) for j in arm.joints]),
        origin_p=np.stack([j.origin_xyz for j in arm.joints]),
        axes=axes,
        K=K,
        K2=K @ K,
        tip_R=rpy_matrix(arm.tip_rpy),
        tip_p=np.asarray(arm.tip_xyz, dtype=float),
    )


def _as_batch(arm: ArmConfig, q: np.ndarray) -> tuple[np.ndarray, bool]:
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    qb = q[None, :] if single else q
    if qb.ndim != 2 or qb.shape[1] != arm.dof:
        raise ValueError(f"joint vector(s) of shape {q.shape} for an arm with {arm.dof} joints")
    return qb, single


def _walk(arm: ArmConfig, qb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint frames (after each joint's rotation) and the tip, all in the base frame, for (N,J) angles:
    R (N,J,3,3), p (N,J,3), R_tip (N,3,3), p_tip (N,3)."""
    ch = _chain(arm)
    return _walk_kernel(np.ascontiguousarray(qb), ch.walk)


@njit(cache=True)
def _walk_kernel(q: np.ndarray, chain: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The chain's product of transforms as compiled loops: one pose is the inner loop of inverse
    kinematics, the simulator and the streaming detector, where numpy's per-call cost on 3x3 matrices is
    ten times the arithmetic; a batch is a session's worth of IMU samples. chain: _Chain.walk."""
    Ro, origin_p, K, K2, tip_R, tip_p = chain
    n, dof = q.shape
    Rs, ps = np.empty((n, dof, 3, 3)), np.empty((n, dof, 3))
    R_tip, p_tip = np.empty((n, 3, 3)), np.empty((n, 3))
    R, T = np.empty((3, 3)), np.empty((3, 3))
    p = np.empty(3)
    for k in range(n):
        R[:] = 0.0
        R[0, 0] = R[1, 1] = R[2, 2] = 1.0
        p[:] = 0.0
        for i in range(dof):
            s, c = math.sin(q[k, i]), 1.0 - math.cos(q[k, i])
            for r in range(3):
                p[r] += R[r, 0] * origin_p[i, 0] + R[r, 1] * origin_p[i, 1] + R[r, 2] * origin_p[i, 2]
            for r in range(3):
                for col in range(3):
                    T[r, col] = R[r, 0] * Ro[i, 0, col] + R[r, 1] * Ro[i, 1, col] + R[r, 2] * Ro[i, 2, col]
            for r in range(3):  # R = T (I + s K + c K^2): Rodrigues about the joint's axis
                for col in range(3):
                    M0 = s * K[i, 0, col] + c * K2[i, 0, col]
                    M1 = s * K[i, 1, col] + c * K2[i, 1, col]
                    M2 = s * K[i, 2, col] + c * K2[i, 2, col]
                    R[r, col] = T[r, col] + T[r, 0] * M0 + T[r, 1] * M1 + T[r, 2] * M2
            Rs[k, i] = R
            ps[k, i] = p
        for r in range(3):
            p_tip[k, r] = p[r] + R[r, 0] * tip_p[0] + R[r, 1] * tip_p[1] + R[r, 2] * tip_p[2]
            for col in range(3):
                R_tip[k, r, col] = R[r, 0] * tip_R[0, col] + R[r, 1] * tip_R[1, col] + R[r, 2] * tip_R[2, col]
    return Rs, ps, R_tip, p_tip


def forward(arm: ArmConfig, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip frame in the base: (R (3,3), p (3,)) for q (J,), or (R (N,3,3), p (N,3)) for q (N,J)."""
    qb, single = _as_batch(arm, q)
    _, _, R_tip, p_tip = _walk(arm, qb)
    return (R_tip[0], p_tip[0]) if single else (R_tip, p_tip)


def link_poses(arm: ArmConfig, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames in the base of each joint's child link (J of them), then the fingertip: R (J+1,3,3) and
    p (J+1,3), for /tf."""
    qb, single = _as_batch(arm, np.asarray(q, dtype=float))
    if not single:
        raise ValueError("link_poses takes one joint vector")
    Rs, ps, R_tip, p_tip = _walk(arm, qb)
    return np.concatenate([Rs[0], R_tip]), np.concatenate([ps[0], p_tip])


def jacobian(arm: ArmConfig, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6,J) of the fingertip at q: rows 0-2 linear velocity, rows 3-5 angular velocity."""
    q = np.asarray(q, dtype=float)
    if q.shape != (arm.dof,):
        raise ValueError(f"jacobian takes one joint vector of {arm.dof} angles, got shape {q.shape}")
    ch = _chain(arm)
    Rs, ps, _, p_tip = _walk(arm, q[None, :])
    return _jacobian_kernel(Rs[0], ps[0], p_tip[0], ch.axes)


@njit(cache=True)
def _jacobian_kernel(Rs: np.ndarray, ps: np.ndarray, p_tip: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Column i is (a_i x (p_tip - o_i), a_i) for joint i's axis a_i and origin o_i in the base, from one
    walk's joint frames (a joint's own rotation leaves its axis where it is, so the frame after it serves)."""
    J = np.empty((6, len(axes)))
    for i in range(len(axes)):
        a = matvec3(Rs[i], axes[i])
        J[:3, i] = cross3(a, p_tip - ps[i])
        J[3:, i] = a
    return J


class _Residual:
    """Position error and weighted finger-direction error, with the Jacobian from the same FK walk
    (_residual_kernel), for the bounded solvers; the warm-started Gauss-Newton steps use the kernel directly."""

    def __init__(self, arm: ArmConfig, p_t: np.ndarray, z_t: np.ndarray) -> None:
        self.arm, self.p_t, self.z_t = arm, p_t, z_t
        self._q: np.ndarray | None = None

    def _eval(self, q: np.ndarray) -> None:
        if self._q is not None and np.array_equal(q, self._q):
            return
        ch = _chain(self.arm)
        self.r, self.J, z = _residual_kernel(np.asarray(q, dtype=float), self.p_t, self.z_t, ch.walk, ch.axes)
        self.e_pos, self.e_ang = _errors_kernel(self.r, z, self.z_t)
        self._q = q.copy()

    def residual(self, q: np.ndarray) -> np.ndarray:
        self._eval(q)
        return self.r

    def jac(self, q: np.ndarray) -> np.ndarray:
        self._eval(q)
        return self.J

    def errors(self, q: np.ndarray) -> tuple[float, float]:
        self._eval(q)
        return self.e_pos, self.e_ang


def _newton(
    arm: ArmConfig, p_t: np.ndarray, z_t: np.ndarray, q0: np.ndarray, tol_position: float, tol_angle: float
) -> np.ndarray | None:
    """Minimum-norm Gauss-Newton steps from q0 until the step is negligible (the first one with a null-space
    step away from the joint limits); None if a step leaves the joint limits or it does not converge within
    the tolerances (the bounded solver takes over). Compiled: this is every sample of every planned path."""
    ch = _chain(arm)
    q, ok = _newton_kernel(
        np.asarray(q0, dtype=float), arm.lower, arm.upper, p_t, z_t, ch.walk, ch.axes, tol_position, tol_angle
    )
    return q if ok else None


@njit(cache=True)
def _newton_kernel(
    q0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    p_t: np.ndarray,
    z_t: np.ndarray,
    chain: tuple[np.ndarray, ...],
    axes: np.ndarray,
    tol_position: float,
    tol_angle: float,
) -> tuple[np.ndarray, bool]:
    dof = len(q0)
    q = np.minimum(np.maximum(q0, lo), hi)
    for k in range(NEWTON_STEPS):
        r, J, _ = _residual_kernel(q, p_t, z_t, chain, axes)
        dq = np.linalg.lstsq(J, -r, rcond=1e-9)[0]
        if k == 0:  # the limit-avoidance step (see _limit_avoidance_kernel)
            dq = dq + _limit_avoidance_kernel(J, q, lo, hi)
        q = q + dq
        for i in range(dof):
            if q[i] < lo[i] or q[i] > hi[i]:
                return q, False
        if np.max(np.abs(dq)) < 1e-11:
            break
    r, _, z = _residual_kernel(q, p_t, z_t, chain, axes)
    e_pos, e_ang = _errors_kernel(r, z, z_t)
    return q, e_pos <= tol_position and e_ang <= tol_angle


@njit(cache=True)
def _errors_kernel(r: np.ndarray, z: np.ndarray, z_t: np.ndarray) -> tuple[float, float]:
    """Position error (m) and finger-direction error (rad) of a residual and its finger direction."""
    return math.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2), math.acos(min(1.0, max(-1.0, dot3(z, z_t))))


@njit(cache=True)
def _residual_kernel(
    q: np.ndarray, p_t: np.ndarray, z_t: np.ndarray, chain: tuple[np.ndarray, ...], axes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """_Residual's r and J (position error, weighted direction error, their Jacobian: dz/dq_i = w_i x z) and
    the finger direction z."""
    Rs, ps, R_tip, p_tip = _walk_kernel(q.reshape(1, -1), chain)
    z = R_tip[0, :, 2].copy()
    r = np.empty(6)
    r[:3] = p_tip[0] - p_t
    r[3:] = DIRECTION_WEIGHT * (z - z_t)
    J = _jacobian_kernel(Rs[0], ps[0], p_tip[0], axes)
    for i in range(len(q)):  # the direction rows: dz/dq_i = w_i x z, weighted
        J[3:, i] = DIRECTION_WEIGHT * cross3(J[3:, i], z)
    return r, J, z


@njit(cache=True)
def _limit_avoidance_kernel(J: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A step within the Jacobian's null space (the tip does not move, to first order) down the gradient of
    the joint-limit cost sum((hi-lo)^2 / (4 (hi-q)(q-lo))) (1 per joint at mid-range, infinite at a limit):
    a redundant arm warm-started along a path otherwise drifts on its minimum-norm steps into a limit,
    where the solution has to jump to another branch. At most NULL_STEP rad per call."""
    span2 = (hi - lo) ** 2
    up, down = np.maximum(hi - q, 1e-6), np.maximum(q - lo, 1e-6)
    grad = span2 * (down - up) / (4.0 * (up * down) ** 2)
    _, sv, Vt = np.linalg.svd(J)
    rank = 0
    for v in sv:
        if v > 1e-9 * sv[0]:
            rank += 1
    step = np.zeros(len(q))
    for k in range(rank, Vt.shape[0]):  # minus the gradient's projection onto the null space
        step -= NULL_GAIN * (Vt[k] * grad).sum() * Vt[k]
    size = np.max(np.abs(step)) if step.size else 0.0
    return step if size <= NULL_STEP else step * (NULL_STEP / size)


def _projected_lm(res: _Residual, q0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Levenberg-Marquardt steps clipped to the joint limits: cheap, and exact for solutions inside the
    limits; the bounded trust-region solver only polishes the best of these when none converged."""
    q = np.clip(q0, lo, hi)
    r = res.residual(q)
    cost = float(r @ r)
    lam = 1e-4
    eye = np.eye(len(q))
    for _ in range(LM_STEPS):
        J = res.jac(q)
        step = -np.linalg.solve(J.T @ J + lam * eye, J.T @ r)
        q_new = np.clip(q + step, lo, hi)
        r_new = res.residual(q_new)
        cost_new = float(r_new @ r_new)
        if cost_new < cost:
            moved = float(np.max(np.abs(q_new - q)))
            stalled = cost - cost_new < 1e-9 * cost  # a local minimum short of the target (or converged)
            q, r, cost = q_new, r_new, cost_new
            lam = max(lam / 3.0, 1e-12)
            if moved < 1e-12 or stalled:
                break
        else:
            lam *= 4.0
            if lam > 1e6:
                break
    return q


def _checked_target(
    arm: ArmConfig, p_target: np.ndarray, z_target: np.ndarray, tol_position: float, tol_angle: float
) -> tuple[np.ndarray, np.ndarray]:
    """The target position and unit finger direction; Unreachable for a malformed one or (planar arms) one
    off the arm's plane."""
    p_t = np.asarray(p_target, dtype=float)
    z_t = np.asarray(z_target, dtype=float)
    nz = float(np.linalg.norm(z_t))
    bad = p_t.shape != (3,) or z_t.shape != (3,) or not np.isfinite(p_t).all()
    if bad or not np.isfinite(nz) or nz < 1e-12:
        raise Unreachable(f"bad target: position {p_target!r}, direction {z_target!r}")
    z_t = z_t / nz
    if arm.plane_normal is not None:
        off_p = abs(float(arm.plane_normal @ p_t))
        off_z = abs(float(arm.plane_normal @ z_t))
        if off_p > tol_position or off_z > tol_angle:
            raise Unreachable(
                f"target {np.round(p_t, 4).tolist()} / direction {np.round(z_t, 3).tolist()} is not in the "
                f"plane of the planar arm '{arm.name}' (normal {arm.plane_normal.tolist()})"
            )
    return p_t, z_t


def _starts(
    arm: ArmConfig, p_t: np.ndarray, z_t: np.ndarray, q0: np.ndarray | None, restarts: int, seed: int
) -> list[np.ndarray]:
    """Where the limit-clipped solves start: q0, the middle of the joint ranges (not for a local solve,
    restarts=0 with a q0) and the `restarts` of SCREENED_STARTS seeded random joint vectors closest to the
    target (one vectorised FK screens them all)."""
    lo, hi = arm.lower, arm.upper
    starts = [] if q0 is None else [np.clip(np.asarray(q0, dtype=float), lo, hi)]
    if q0 is None or restarts > 0:
        starts.append(0.5 * (lo + hi))
    if restarts > 0:
        pool = np.random.default_rng(seed).uniform(lo, hi, size=(max(SCREENED_STARTS, restarts), arm.dof))
        R_pool, p_pool = forward(arm, pool)
        cost = np.linalg.norm(p_pool - p_t, axis=1)
        cost += DIRECTION_WEIGHT * np.linalg.norm(R_pool[:, :, 2] - z_t, axis=1)
        starts.extend(pool[np.argsort(cost)[:restarts]])
    return starts


def inverse(
    arm: ArmConfig,
    p_target: np.ndarray,
    z_target: np.ndarray,
    q0: np.ndarray | None = None,
    *,
    tol_position: float = 1e-4,
    tol_angle: float = 1e-3,
    restarts: int = 8,
    seed: int = 0,
) -> np.ndarray:
    """Joint angles within the limits that put the fingertip frame's origin at `p_target` with its +z along
    `z_target` (the finger direction). Tries q0 first by Gauss-Newton steps (so that successive targets
    give nearby solutions), then limit-clipped Levenberg-Marquardt from q0, the middle of the joint ranges
    and the `restarts` best of SCREENED_STARTS uniformly random joint vectors drawn from `seed`, then a
    bounded least-squares solve from the best of those. With q0 and restarts=0 only q0 is tried (a local
    solve: following a path, a solution from elsewhere would be another branch).
    Raises Unreachable when none reaches the tolerances (m, rad)."""
    p_t, z_t = _checked_target(arm, p_target, z_target, tol_position, tol_angle)
    lo, hi = arm.lower, arm.upper
    res = _Residual(arm, p_t, z_t)
    if q0 is not None:  # the usual case along a path: a few Gauss-Newton steps from the last solution
        q = _newton(arm, p_t, z_t, q0, tol_position, tol_angle)
        if q is not None:
            return q
    best: tuple[float, np.ndarray] | None = None
    for start in _starts(arm, p_t, z_t, q0, restarts, seed):
        q = _projected_lm(res, start, lo, hi)
        e_pos, e_ang = res.errors(q)
        if e_pos <= tol_position and e_ang <= tol_angle:
            return q
        score = e_pos + DIRECTION_WEIGHT * e_ang
        if best is None or score < best[0]:
            best = (score, q)
    # the best clipped attempt may sit against a limit short of a solution along it: a bounded solve
    x0 = np.clip(best[1], lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))  # type: ignore[index]
    sol = least_squares(
        res.residual, x0, jac=res.jac, bounds=(lo, hi), method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=50
    )
    e_pos, e_ang = res.errors(sol.x)
    if e_pos <= tol_position and e_ang <= tol_angle:
        return sol.x
    raise Unreachable(
        f"fingertip target {np.round(p_t, 4).tolist()} with direction {np.round(z_t, 3).tolist()} is out of "
        f"reach of arm '{arm.name}' within its joint limits (best: {e_pos * 1000:.1f} mm, "
        f"{np.degrees(e_ang):.1f} deg off)"
    )
