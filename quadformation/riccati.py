"""Continuous-time LQR for small dense problems: Laub's Schur method, checked, with a fallback.

python-control's ``lqr`` (without slycot: scipy's ``solve_continuous_are``) costs ~2.6 ms
per 12-state design, most of it argument validation, the extended (2n + m) pencil and its
generalized Schur form; a sweep designs one gain per rule per sample. Laub's method on the
2n x 2n Hamiltonian

    H = [[A, -B R^-1 B^T], [-Q, -A^T]]

is a real Schur form ordered with its n stable eigenvalues first, H U = U T; the stable
invariant subspace spanned by the first n Schur vectors [U11; U21] gives the stabilizing
solution P = U21 U11^-1 (Laub 1979). :func:`care_schur` computes it and checks it
(:class:`CareCheck`); :func:`lqr` takes it when the check passes and python-control's solver
otherwise, so a problem the fast path cannot solve accurately is no worse off, and memoizes
designs by their exact inputs within the process (:data:`CACHE_SIZE` entries).
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg

#: Accepted Riccati residual ||A^T P + P A - P B R^-1 B^T P + Q||_F / ||Q||_F of the fast path.
RESIDUAL_TOL = 1e-10
#: Accepted asymmetry ||P - P^T||_F / ||P||_F of U21 U11^-1 before it is symmetrized: the
#: exact solution is symmetric, so a larger asymmetry says the subspace was computed poorly.
ASYMMETRY_TOL = 1e-10
#: Designs kept per process (a paper rule base is 9; a sweep varying only the plant reuses them).
CACHE_SIZE = 512


@dataclass(frozen=True)
class CareCheck:
    """How well a Riccati solution P of an n-state problem (A, B, Q, R) holds up.

    Attributes
    ----------
    n : states.
    stable_count : eigenvalues of H the ordered Schur form put in the open left half plane
        (n when the Hamiltonian has no imaginary-axis eigenvalues).
    residual : ||A^T P + P A - P B R^-1 B^T P + Q||_F / ||Q||_F (inf for Q = 0).
    asymmetry : ||X - X^T||_F / ||X||_F of X = U21 U11^-1 before symmetrizing.
    positive_definite : P (symmetrized) has a Cholesky factor.
    max_real_eig : 1/s, largest real part of the eigenvalues of A - B K.
    """

    n: int
    stable_count: int
    residual: float
    asymmetry: float
    positive_definite: bool
    max_real_eig: float

    @property
    def passed(self) -> bool:
        """True when P is the accurate stabilizing solution."""
        return (self.stable_count == self.n and self.residual <= RESIDUAL_TOL
                and self.asymmetry <= ASYMMETRY_TOL and self.positive_definite
                and self.max_real_eig < 0.0)


@dataclass(frozen=True)
class LqrSolution:
    """One LQR design, u = -K x. Arrays are read-only (they may be shared through the cache).

    Attributes
    ----------
    K : (m, n) state-feedback gain R^-1 B^T P.
    P : (n, n) stabilizing Riccati solution, symmetric positive definite.
    closed_loop_eigs : (n,) complex, eigenvalues of A - B K, 1/s.
    method : "schur" (:func:`care_schur`, checked) or "python-control" (the fallback).
    """

    K: np.ndarray
    P: np.ndarray
    closed_loop_eigs: np.ndarray
    method: str


def care_schur(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, CareCheck]:
    """Stabilizing solution of A^T P + P A - P B R^-1 B^T P + Q = 0 by Laub's Schur method.

    Parameters
    ----------
    A : (n, n), B : (n, m), Q : (n, n) symmetric positive semidefinite, R : (m, m)
        symmetric positive definite; float.

    Returns
    -------
    P : (n, n) the symmetrized solution.  K : (m, n) R^-1 B^T P.
    closed_loop_eigs : (n,) complex eigenvalues of A - B K.
    check : CareCheck; use the solution only where ``check.passed``.

    Raises
    ------
    numpy.linalg.LinAlgError : R or U11 is singular (U11: the stable subspace is not
        a graph over the states, e.g. an unstabilizable pair).
    ValueError : non-finite entries.
    """
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    H = np.empty((2 * n, 2 * n))
    H[:n, :n], H[:n, n:], H[n:, :n], H[n:, n:] = A, -G, -Q, -A.T
    _, U, sdim = scipy.linalg.schur(H, output="real", sort="lhp")
    U11, U21 = U[:n, :n], U[n:, :n]
    X = np.linalg.solve(U11.T, U21.T).T  # U21 U11^-1
    if not np.isfinite(X).all():
        raise np.linalg.LinAlgError("U11 is numerically singular")
    P = 0.5 * (X + X.T)
    K = np.linalg.solve(R, B.T @ P)
    AtP = A.T @ P
    norm_q = np.linalg.norm(Q)
    residual = np.linalg.norm(AtP + AtP.T - P @ G @ P + Q) / norm_q if norm_q > 0 else np.inf
    try:
        np.linalg.cholesky(P)
        positive = True
    except np.linalg.LinAlgError:
        positive = False
    eigs = np.linalg.eigvals(A - B @ K)
    check = CareCheck(n=n, stable_count=int(sdim), residual=float(residual),
                      asymmetry=float(np.linalg.norm(X - X.T) / np.linalg.norm(X)),
                      positive_definite=positive, max_real_eig=float(eigs.real.max()))
    return P, K, eigs, check


class _DesignCache:
    """A bounded least-recently-used map from the bytes of (A, B, Q, R) to an LqrSolution."""

    def __init__(self, maxsize: int):
        self.maxsize = maxsize
        self._items: OrderedDict[tuple, LqrSolution] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple) -> LqrSolution | None:
        with self._lock:
            sol = self._items.get(key)
            if sol is not None:
                self._items.move_to_end(key)
            return sol

    def put(self, key: tuple, sol: LqrSolution) -> None:
        with self._lock:
            self._items[key] = sol
            self._items.move_to_end(key)
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        return len(self._items)


#: Process-local memo of :func:`lqr` (read-only solutions, so sharing them is safe).
_CACHE = _DesignCache(CACHE_SIZE)
# A worker forked while another thread held the lock would wait on it forever.
os.register_at_fork(after_in_child=lambda: setattr(_CACHE, "_lock", threading.Lock()))


def clear_cache() -> None:
    """Forget every memoized design (e.g. to time the solver itself)."""
    _CACHE.clear()


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)  # an own copy: the caller's arrays stay the caller's
    a.setflags(write=False)
    return a


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> LqrSolution:
    """Continuous-time LQR gain of (A, B) for the cost integral of x^T Q x + u^T R u.

    Laub's method (:func:`care_schur`) when its solution passes its check, else
    python-control's ``lqr``, whose exceptions propagate unchanged. Designs are memoized
    by the exact bytes (and shapes) of A, B, Q and R.

    Parameters
    ----------
    A : (n, n), B : (n, m), Q : (n, n), R : (m, m), array-like of floats.

    Returns
    -------
    LqrSolution with read-only arrays.
    """
    A, B, Q, R = (np.ascontiguousarray(M, dtype=float) for M in (A, B, Q, R))
    key = (A.shape, B.shape, A.tobytes(), B.tobytes(), Q.tobytes(), R.tobytes())
    sol = _CACHE.get(key)
    if sol is not None:
        return sol
    try:
        P, K, E, check = care_schur(A, B, Q, R)
        fast = check.passed
    except (ValueError, np.linalg.LinAlgError):  # e.g. non-finite A, singular R: ct's error
        fast = False
    method = "schur"
    if not fast:
        K, P, E = ct.lqr(A, B, Q, R)
        method = "python-control"
    sol = LqrSolution(K=_frozen(K), P=_frozen(P), closed_loop_eigs=_frozen(E), method=method)
    _CACHE.put(key, sol)
    return sol
