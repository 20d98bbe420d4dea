"""Safety barrier certificates for double integrators (Wang, Ames & Egerstedt 2017), as a
filter of the followers' references.

Each follower is modelled as a double integrator p_ddot = a whose tracking loop commands
a = kp (p_ref - p) + kv (v_ref - v). Two drones i, j at distance d = |dp| (dp = p_i - p_j,
dv = v_i - v_j) that can brake at alpha_i + alpha_j = A keep at least D apart as long as

    h_ij = sqrt(2 A (d - D)) + dp . dv / d >= 0,

and h stays non-negative when h_dot >= -gamma h, which is linear in the accelerations:

    -dp . (a_i - a_j) <= gamma h d + A (dp . dv) / sqrt(2 A (d - D)) + |dv|^2 - (dp . dv)^2 / d^2.

A drone and an obstacle (signed distance d to the surface, outward normal n, kept at D =
collision radius + margin) give the same form with the obstacle still and n . a in place of
dp . a / d (the distance to a convex set has a positive semi-definite Hessian, so d_ddot >=
n . a: the constraint is the conservative side):

    -n . a_i <= gamma h + alpha (n . v_i) / sqrt(2 alpha (d - D)),  h = sqrt(2 alpha (d - D)) + n . v_i.

Each follower's acceleration is bounded, -alpha <= a_axis <= alpha, a hard constraint (the
braking the barriers assume is then always available); the barriers are soft (a slack of
weight ``slack_weight``): when the tracking loop has let one go negative, the filter asks for
as much as the bounds allow instead of an unbounded acceleration. The leader flies its own path and does not take part: a follower carries the whole
leader-follower constraint with A = alpha. Centralized, one QP over every follower's
acceleration keeps every row; decentralized, each follower solves its own, taking half of
each follower-follower row (Wang et al.'s split), all of its leader and obstacle rows. The
nearest safe acceleration (:func:`quadformation.safety.qp.nearest_safe`) becomes the
nearest reference: p_ref += (a_safe - a_nominal) / kp. A follower whose nominal
acceleration meets its constraints keeps its reference bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.jit import kernel
from quadformation.obstacles.sensing import ObstacleSensing, next_sensed, no_sensing
from quadformation.safety.qp import QPWork, nearest_safe, qp_work

#: Filter modes of the compiled code (``safety.mode``).
OFF, CENTRALIZED, DECENTRALIZED = 0, 1, 2
MODES = {"off": OFF, "centralized": CENTRALIZED, "decentralized": DECENTRALIZED}
#: Most followers a centralized filter takes (its QP has 3 n variables and n^2 / 2 rows);
#: larger formations use the decentralized one.
MAX_CENTRALIZED = 64
#: Obstacles within range that enter one follower's constraints, nearest first.
MAX_OBSTACLE_ROWS = 16
#: Rows of a follower's acceleration bound, -alpha <= a_axis <= alpha.
BOUND_ROWS = 6
#: Least d - D under the square root (m): at the boundary the barrier's slope is unbounded.
MIN_GAP = 1e-9


class SafetyParams(NamedTuple):
    """The safety filter's constants (``[safety]``), compiled as a typed tuple."""

    mode: int  #: OFF | CENTRALIZED | DECENTRALIZED
    radius: float  #: m, D between two drones' centres
    obstacle_radius: float  #: m, D between a drone's centre and an obstacle's surface
    alpha: float  #: m/s^2, each drone's braking acceleration
    gamma: float  #: 1/s, class-K gain
    kp: float  #: 1/s^2, the tracking loop's stiffness (model)
    kv: float  #: 1/s, its damping
    range: float  #: m, drones farther than this (beyond the radius) enter no constraint
    leader: bool  #: keep the followers off the leader
    weight: float  #: slack weight
    sensing: ObstacleSensing  #: the obstacles within ``range`` of a follower


def safety_params(sc) -> SafetyParams:
    """The compiled constants of a scenario's ``[safety]`` (mode OFF when it is off)."""
    from quadformation.config.obstacles import collision_radius, safety_radius
    from quadformation.obstacles.sensing import obstacle_sensing

    s = sc.safety
    sensing = obstacle_sensing(sc, sensing_range=s.range) if s.active else no_sensing()
    return SafetyParams(mode=MODES[s.mode], radius=safety_radius(sc),
                        obstacle_radius=collision_radius(sc) + s.margin, alpha=s.accel_max,
                        gamma=s.gamma, kp=s.kp, kv=s.kv, range=s.range, leader=s.leader,
                        weight=s.slack_weight, sensing=sensing)


def safety_work(n_drones: int, mode: int) -> QPWork:
    """The filter's scratch for a formation of ``n_drones`` (leader included)."""
    n = n_drones - 1
    own = 1 + MAX_OBSTACLE_ROWS + BOUND_ROWS  # a follower's leader, obstacle and bound rows
    if mode == CENTRALIZED:
        return qp_work(n * (n - 1) // 2 + n * own, 3 * n)
    if mode == DECENTRALIZED:
        return qp_work(n - 1 + own, 3)
    return qp_work(1, 1)


@kernel
def pair_row(x, i, j, radius, brake):
    """The barrier of drones i and j (paper states x (N, 12)) with joint braking ``brake``
    (A): (dx, dy, dz, d, dp . dv, sqrt(2 A (d - D)), h, |dv|^2)."""
    dx, dy, dz = x[i, 6] - x[j, 6], x[i, 8] - x[j, 8], x[i, 10] - x[j, 10]
    vx, vy, vz = x[i, 7] - x[j, 7], x[i, 9] - x[j, 9], x[i, 11] - x[j, 11]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    pv = dx * vx + dy * vy + dz * vz
    root = math.sqrt(2.0 * brake * max(d - radius, MIN_GAP))
    return dx, dy, dz, d, pv, root, root + pv / d, vx * vx + vy * vy + vz * vz


@kernel
def _pair_bound(gamma, brake, d, pv, root, h, vv):
    """The right-hand side of a pair's row."""
    return gamma * h * d + brake * pv / root + vv - pv * pv / (d * d)


@kernel
def _nominal(x, ref, i, kp, kv, a):
    """The follower's nominal acceleration kp (p_ref - p) + kv (v_ref - v) into a (3,)."""
    for axis in range(3):
        p, v = 6 + 2 * axis, 7 + 2 * axis
        a[axis] = kp * (ref[i, p] - x[i, p]) + kv * (ref[i, v] - x[i, v])


@kernel
def _obstacle_rows(x, i, sp, A, b, row, col):
    """Follower i's rows for the obstacles within range, nearest first (at most
    MAX_OBSTACLE_ROWS), into A[row:, col:col + 3] and b; returns the next row."""
    used = 0
    best, who = -math.inf, -1
    while used < MAX_OBSTACLE_ROWS:
        best, who, bx, by, bz = next_sensed(sp.sensing, x[i, 6], x[i, 8], x[i, 10], best, who)
        if who < 0:
            break
        nv = bx * x[i, 7] + by * x[i, 9] + bz * x[i, 11]
        root = math.sqrt(2.0 * sp.alpha * max(best - sp.obstacle_radius, MIN_GAP))
        h = root + nv
        for q in range(A.shape[1]):
            A[row, q] = 0.0
        A[row, col], A[row, col + 1], A[row, col + 2] = -bx, -by, -bz
        b[row] = sp.gamma * h + sp.alpha * nv / root
        row += 1
        used += 1
    return row


@kernel
def _set_pair(A, b, row, dx, dy, dz, col_i, col_j, bound):
    """Row -dp . a_i (+ dp . a_j when col_j >= 0) <= bound (a soft row)."""
    for q in range(A.shape[1]):
        A[row, q] = 0.0
    A[row, col_i], A[row, col_i + 1], A[row, col_i + 2] = -dx, -dy, -dz
    if col_j >= 0:
        A[row, col_j], A[row, col_j + 1], A[row, col_j + 2] = dx, dy, dz
    b[row] = bound


@kernel
def _near(x, i, j, reach):
    """True when drones i and j are within ``reach`` (m) of each other."""
    dx, dy, dz = x[i, 6] - x[j, 6], x[i, 8] - x[j, 8], x[i, 10] - x[j, 10]
    return dx * dx + dy * dy + dz * dz <= reach * reach


@kernel
def _apply(ref, i, work, col, kp):
    """Shift follower i's position reference by (a_safe - a_nominal) / kp, where it moved."""
    for axis in range(3):
        da = work.u[col + axis] - work.u0[col + axis]
        if da != 0.0:
            ref[i, 6 + 2 * axis] += da / kp


@kernel
def build_rows(x, ref, sp, work, i_only):
    """The filter's QP in ``work`` (rows A, b and the nominal u0): every follower's
    (``i_only`` = 0) or follower i_only's own (decentralized). Returns (m, n)."""
    N = x.shape[0]
    A, b = work.A, work.b
    soft = 1.0 / sp.weight
    for j in range(work.inv_weight.shape[0]):  # every barrier row soft, the bounds hard
        work.inv_weight[j] = soft
    row = 0
    first, last = (1, N) if i_only == 0 else (i_only, i_only + 1)
    reach = sp.range + sp.radius
    for i in range(first, last):
        col = 3 * (i - first)
        _nominal(x, ref, i, sp.kp, sp.kv, work.u0[col:col + 3])
        if sp.leader and _near(x, i, 0, reach):
            dx, dy, dz, d, pv, root, h, vv = pair_row(x, i, 0, sp.radius, sp.alpha)
            _set_pair(A, b, row, dx, dy, dz, col, -1,
                      _pair_bound(sp.gamma, sp.alpha, d, pv, root, h, vv))
            row += 1
        for j in range(1, N):
            if j == i or not _near(x, i, j, reach):
                continue
            if i_only == 0 and j < i:
                continue  # each pair once
            dx, dy, dz, d, pv, root, h, vv = pair_row(x, i, j, sp.radius, 2.0 * sp.alpha)
            bound = _pair_bound(sp.gamma, 2.0 * sp.alpha, d, pv, root, h, vv)
            if i_only == 0:
                _set_pair(A, b, row, dx, dy, dz, col, 3 * (j - first), bound)
            else:
                _set_pair(A, b, row, dx, dy, dz, col, -1, 0.5 * bound)
            row += 1
        row = _obstacle_rows(x, i, sp, A, b, row, col)
        for axis in range(3):  # the acceleration the barrier assumes: |a_axis| <= alpha
            for sign in (1.0, -1.0):
                for q in range(A.shape[1]):
                    A[row, q] = 0.0
                A[row, col + axis] = sign
                b[row] = sp.alpha
                work.inv_weight[row] = 0.0
                row += 1
    return row, 3 * (last - first)


@kernel
def filter_references(x, ref, sp, work):
    """The safety filter (``[safety]``) on the references of control update: the
    followers' position references ``ref`` (N, 12) moved, in place, by the least change of
    their nominal accelerations that keeps every barrier h >= 0, from the measured states x
    (N, 12). Returns the number of active constraints (0: no reference changed), or -1
    when a QP ran out of active-set steps."""
    if sp.mode == OFF:
        return 0
    N = x.shape[0]
    if sp.mode == CENTRALIZED:
        m, n = build_rows(x, ref, sp, work, 0)
        active = nearest_safe(work, m, n)
        if active != 0:
            for i in range(1, N):
                _apply(ref, i, work, 3 * (i - 1), sp.kp)
        return active
    total = 0
    for i in range(1, N):
        m, n = build_rows(x, ref, sp, work, i)
        active = nearest_safe(work, m, n)
        if active != 0:
            _apply(ref, i, work, 0, sp.kp)
        total = -1 if active < 0 or total < 0 else total + active
    return total
