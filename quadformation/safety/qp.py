"""The nearest safe input: a small QP solved exactly by a compiled active-set method.

The safety filter's problem (:mod:`quadformation.safety.barrier`) is the projection

    minimize    1/2 |u - u0|^2 + sum_j w_j/2 s_j^2     over u (n,) and the slack s (m,)
    subject to  A u <= b + s

of the nominal input u0 onto the constraints A u <= b. A soft row (the barriers) has a
slack of weight w_j, so that a set of barriers no input meets is violated as little as
w_j allows (never dropped, never a failed solve); a hard row (an acceleration bound) has
none (1 / w_j = 0, ``work.inv_weight``), and the hard rows must admit some input. Its dual
is a non-negative quadratic program in the multipliers lambda (m,):

    minimize 1/2 lambda' G lambda - c' lambda,  lambda >= 0,
    G = A A' + diag(1 / w),  c = A u0 - b,

with u = u0 - A' lambda and s_j = lambda_j / w_j. Lawson and Hanson's active-set method
(their NNLS, written with G and c) reaches the exact optimum in finitely many steps, its
passive rows independent; each step solves G_PP z = c_P for the passive set P by a
Cholesky factorization. ``tests/test_safety.py`` holds the result to Clarabel's (through qpsolvers)
on random instances. A u0 that meets every constraint is returned as it is, bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.jit import kernel

#: Largest number of active-set steps (each adds one constraint; a QP of m rows needs at
#: most a few times m).
MAX_STEPS = 500
#: A multiplier's gradient below this counts as zero (the optimality tolerance).
TOLERANCE = 1e-12


class QPWork(NamedTuple):
    """Scratch memory of :func:`nearest_safe` for up to ``m`` constraints and ``n``
    variables (allocated once, ahead of the flight: the solver allocates nothing)."""

    A: np.ndarray  #: (m, n) constraint rows
    b: np.ndarray  #: (m,) bounds
    inv_weight: np.ndarray  #: (m,) 1 / slack weight of each row (0: a hard row)
    u0: np.ndarray  #: (n,) nominal input
    u: np.ndarray  #: (n,) the nearest safe input
    lam: np.ndarray  #: (m,) multipliers
    z: np.ndarray  #: (m,) trial multipliers
    grad: np.ndarray  #: (m,) c - G lambda
    passive: np.ndarray  #: (m,) bool, constraints in the passive (active) set
    index: np.ndarray  #: (m,) int64, the passive set's rows in order
    chol: np.ndarray  #: (m, m) Cholesky factor of G_PP
    rhs: np.ndarray  #: (m,) right-hand side, then solution, of G_PP z = c_P


def qp_work(m: int, n: int) -> QPWork:
    """Scratch of :func:`nearest_safe` for up to m constraints and n variables."""
    m, n = max(m, 1), max(n, 1)
    return QPWork(A=np.zeros((m, n)), b=np.zeros(m), inv_weight=np.zeros(m), u0=np.zeros(n),
                  u=np.zeros(n),
                  lam=np.zeros(m), z=np.zeros(m), grad=np.zeros(m),
                  passive=np.zeros(m, dtype=np.bool_), index=np.zeros(m, dtype=np.int64),
                  chol=np.zeros((m, m)), rhs=np.zeros(m))


@kernel
def _gram(work, j, k, n):
    """G_jk = a_j . a_k (+ 1 / w_j on the diagonal)."""
    g = 0.0
    for q in range(n):
        g += work.A[j, q] * work.A[k, q]
    return g + work.inv_weight[j] if j == k else g


@kernel
def _solve_passive(work, size, n):
    """z_P = G_PP^-1 c_P (c = A u0 - b) by Cholesky, into work.z at the passive rows."""
    A, idx, L, y = work.A, work.index, work.chol, work.rhs
    for r in range(size):
        for col in range(r + 1):
            s = _gram(work, idx[r], idx[col], n)
            for q in range(col):
                s -= L[r, q] * L[col, q]
            L[r, col] = math.sqrt(s) if r == col else s / L[col, col]
    for r in range(size):  # forward: L y = c_P
        j = idx[r]
        s = -work.b[j]
        for q in range(n):
            s += A[j, q] * work.u0[q]
        for q in range(r):
            s -= L[r, q] * y[q]
        y[r] = s / L[r, r]
    for r in range(size - 1, -1, -1):  # back: L' z = y
        s = y[r]
        for q in range(r + 1, size):
            s -= L[q, r] * y[q]
        y[r] = s / L[r, r]
    for r in range(size):
        work.z[idx[r]] = y[r]


@kernel
def _gradient(work, m, n):
    """grad = c - G lambda = (A u - b) - lambda / w, with u = u0 - A' lambda (into work.u)."""
    A = work.A
    for q in range(n):
        s = work.u0[q]
        for j in range(m):
            s -= A[j, q] * work.lam[j]
        work.u[q] = s
    for j in range(m):
        s = -work.b[j] - work.lam[j] * work.inv_weight[j]
        for q in range(n):
            s += A[j, q] * work.u[q]
        work.grad[j] = s


@kernel
def nearest_safe(work, m, n):
    """The nearest input to ``work.u0[:n]`` that meets ``work.A[:m, :n] u <= work.b[:m]``
    (each row's slack weighted by 1 / ``work.inv_weight[j]``), into ``work.u[:n]``.

    Returns
    -------
    int : the number of constraints the solution holds with a positive multiplier (0: u0
        met every constraint and ``work.u`` is u0 exactly); -1 if the active-set method ran
        out of steps (``work.u`` then holds its last iterate, which meets the constraints it
        has taken in).
    """
    inside = True
    for j in range(m):
        s = -work.b[j]
        for q in range(n):
            s += work.A[j, q] * work.u0[q]
        if s > 0.0:
            inside = False
            break
    if inside:
        for q in range(n):
            work.u[q] = work.u0[q]
        return 0
    for j in range(m):
        work.lam[j] = 0.0
        work.passive[j] = False
    size = 0
    for _ in range(MAX_STEPS):
        _gradient(work, m, n)
        best, t = TOLERANCE, -1
        for j in range(m):
            if not work.passive[j] and work.grad[j] > best:
                best, t = work.grad[j], j
        if t < 0:
            return size
        work.passive[t] = True
        work.index[size] = t
        size += 1
        while True:  # Lawson-Hanson's inner loop: keep the passive multipliers positive
            _solve_passive(work, size, n)
            alpha = 2.0
            for r in range(size):
                j = work.index[r]
                if work.z[j] <= 0.0:
                    step = work.lam[j] / (work.lam[j] - work.z[j])
                    alpha = min(alpha, step)
            if alpha > 1.0:
                for r in range(size):
                    j = work.index[r]
                    work.lam[j] = work.z[j]
                break
            kept = 0
            for r in range(size):
                j = work.index[r]
                work.lam[j] += alpha * (work.z[j] - work.lam[j])
                if work.lam[j] <= 1e-15 * (1.0 + abs(work.z[j])):
                    work.lam[j] = 0.0
                    work.passive[j] = False
                else:
                    work.index[kept] = j
                    kept += 1
            size = kept
            if size == 0:
                break
    _gradient(work, m, n)
    return -1
