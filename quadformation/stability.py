"""A stability certificate for the blended PDC loop: a common quadratic Lyapunov function.

The PDC closed loop of the T-S model (Eq. 19), without its affine terms d_i and the
reference, is the homogeneous system::

    x_dot = sum_i sum_j mu_i mu_j G_ij x,        G_ij = A_i - B_i K_j.

Tanaka & Wang's sufficient condition (Fuzzy Control Systems Design and Analysis: A Linear
Matrix Inequality Approach, 2001, Ch. 2): the origin is globally asymptotically stable for
*every* admissible membership history if there is one P = P^T > 0 with::

    G_ii^T P + P G_ii < 0                                   for all i,
    H_ij^T P + P H_ij <= 0,  H_ij = (G_ij + G_ji) / 2      for i < j with mu_i mu_j != 0.

Gaussian memberships never vanish, so every pair counts. Both conditions are linear in P
and are solved here as LMIs with cvxpy (an optional dependency, extra ``lmi``). The
scale of P is free; it is fixed by P >= I, and strictness by a margin ``-eps I``.

The decay-rate variant (same book, Ch. 3) is the largest alpha with
(G + alpha I)^T P + P (G + alpha I) <= 0 for all the matrices above: it is the rate
e^{-alpha t} of the certified bound ||x(t)|| <= c e^{-alpha t} ||x(0)||, and the condition
above holds iff alpha > 0. It is found by bisection between two closed-form brackets
(see :func:`decay_rate_bracket`), so its sign tells a genuinely infeasible design (alpha
clearly negative) from a solver's numerical trouble at the boundary (alpha ~ 0).
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from quadformation.errors import ParameterError

#: Solvers tried in order (both ship with cvxpy 1.5+; SCS is the first-order fallback).
DEFAULT_SOLVERS = ("CLARABEL", "SCS")


@dataclass(frozen=True)
class PDCStabilityResult:
    """Outcome of the common-Lyapunov-function test of the PDC loop.

    Attributes
    ----------
    feasible : True if a certificate P was found, False if the LMIs are infeasible,
        None if the test could not be run (cvxpy missing, solver failure).
    solver : name of the solver that gave the answer ("none" if none ran).
    n_rules : number of distinct rules tested (after removing duplicates).
    n_lmis : number of matrix inequalities besides P >= I (r diagonal + r (r - 1) / 2 pairs).
    min_eig_P : smallest eigenvalue of the returned P (>= 1 by the normalization P >= I);
        None when no P is available.
    max_lmi_eig : 1/s, largest eigenvalue over all LMIs of P^-1/2 (M^T P + P M) P^-1/2
        (independent of the scale of P), at the certificate P if feasible, else at the P
        of the best decay rate found; negative means every inequality holds strictly,
        and it is <= -2 alpha at a P certifying decay rate alpha. None when no P.
    decay_rate : 1/s, the largest certified alpha (bisection), or None if not computed.
        Positive iff the design is certified; its size shows how far from the boundary.
    message : a sentence for the user: what was tested and what it means.
    """

    feasible: bool | None
    solver: str
    n_rules: int
    n_lmis: int
    min_eig_P: float | None
    max_lmi_eig: float | None
    decay_rate: float | None
    message: str

    def as_dict(self) -> dict:
        """Plain JSON-serializable dict of the fields."""
        return asdict(self)


def unique_rules(A: np.ndarray, B: np.ndarray, K: np.ndarray, *, rtol: float = 1e-9,
                 atol: float = 1e-12) -> np.ndarray:
    """Indices of the first occurrence of each distinct rule (A_i, B_i, K_i).

    The paper's nine operating points hold hover three times; duplicates add no
    information but would make the pair LMIs repeat.

    Parameters
    ----------
    A : (r, n, n), B : (r, n, m), K : (r, m, n).

    Returns
    -------
    (r_unique,) int indices into the rule axis, ascending.
    """
    keep: list[int] = []
    for i in range(len(A)):
        if not any(np.allclose(A[i], A[j], rtol=rtol, atol=atol)
                   and np.allclose(B[i], B[j], rtol=rtol, atol=atol)
                   and np.allclose(K[i], K[j], rtol=rtol, atol=atol) for j in keep):
            keep.append(i)
    return np.array(keep, dtype=int)


def pdc_lmi_matrices(A: np.ndarray, B: np.ndarray, K: np.ndarray,
                     pairs: Sequence[tuple[int, int]] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The matrices of the Tanaka-Wang conditions.

    Parameters
    ----------
    A : (r, n, n), B : (r, n, m), K : (r, m, n), rules already deduplicated.
    pairs : (i, j) with i < j whose memberships can be active together; default all.

    Returns
    -------
    diag : (r, n, n), G_ii = A_i - B_i K_i.
    cross : (p, n, n), H_ij = (G_ij + G_ji) / 2 for each pair.
    """
    A, B, K = (np.asarray(a, dtype=float) for a in (A, B, K))
    r = len(A)
    G = A[:, None] - np.einsum("inm,jmk->ijnk", B, K)  # G[i, j] = A_i - B_i K_j
    if pairs is None:
        pairs = list(itertools.combinations(range(r), 2))
    diag = np.array([G[i, i] for i in range(r)])
    cross = np.array([(G[i, j] + G[j, i]) / 2 for i, j in pairs]).reshape(-1, *A.shape[1:])
    return diag, cross


def decay_rate_bracket(mats: np.ndarray) -> tuple[float, float]:
    """Closed-form bounds (lo, hi) on the best decay rate of matrices (k, n, n).

    lo = min_k -lambda_max((M_k + M_k^T) / 2): P = I satisfies every inequality at lo.
    hi = min_k -max Re eig(M_k): (M + alpha I)^T P + P (M + alpha I) <= 0 with P > 0
    forces M + alpha I to have no eigenvalue in the open right half plane.
    """
    lo = min(-np.linalg.eigvalsh((m + m.T) / 2).max() for m in mats)
    hi = min(-np.linalg.eigvals(m).real.max() for m in mats)
    return float(lo), float(hi)


def _lyap_eigs(mats: np.ndarray, P: np.ndarray) -> np.ndarray:
    """lambda_max(P^-1/2 (M^T P + P M) P^-1/2) of each matrix (k,), 1/s."""
    w, V = np.linalg.eigh(P)
    S = V @ np.diag(w ** -0.5) @ V.T
    return np.array([np.linalg.eigvalsh(S @ (m.T @ P + P @ m) @ S).max() for m in mats])


class _LmiProblem:
    """The parametrized LMI family in P, built once (cvxpy DPP) and re-solved per alpha."""

    def __init__(self, cp, diag: np.ndarray, cross: np.ndarray, eps: float):
        n = diag.shape[1]
        self.cp = cp
        self.P = cp.Variable((n, n), symmetric=True)
        self.alpha = cp.Parameter(value=0.0)
        eye = np.eye(n)
        cons = [self.P >> eye]
        for m, margin in [(m, eps) for m in diag] + [(m, 0.0) for m in cross]:
            lhs = m.T @ self.P + self.P @ m + 2 * self.alpha * self.P
            cons.append((lhs + lhs.T) / 2 << -margin * eye)
        self.problem = cp.Problem(cp.Minimize(0), cons)

    def solve(self, alpha: float, solvers: Sequence[str]
              ) -> tuple[bool | None, str, np.ndarray | None]:
        """(feasible, solver, P) at decay rate alpha; None if no solver gave a clear answer."""
        cp = self.cp
        self.alpha.value = alpha
        for name in solvers:
            if name not in cp.installed_solvers():
                continue
            try:
                with warnings.catch_warnings():
                    # "Solution may be inaccurate": handled below through the status.
                    warnings.simplefilter("ignore", UserWarning)
                    self.problem.solve(solver=name)
            except cp.error.SolverError:
                continue
            status = self.problem.status
            if status == cp.OPTIMAL:
                return True, name, np.array(self.P.value)
            if status == cp.INFEASIBLE:
                return False, name, None
            # *_inaccurate: try the next solver before giving up
        return None, ",".join(solvers), None


def check_pdc_stability(A: np.ndarray, B: np.ndarray, K: np.ndarray, *, eps: float = 1e-6,
                        pairs: Sequence[tuple[int, int]] | None = None,
                        decay_rate: bool = True, decay_tol: float = 1e-3,
                        solvers: Sequence[str] = DEFAULT_SOLVERS,
                        dedupe: bool = True,
                        state_scale: np.ndarray | None = None) -> PDCStabilityResult:
    """Search for a common P certifying the blended PDC loop (Tanaka & Wang).

    Parameters
    ----------
    A : (r, n, n) local state matrices, B : (r, n, m) input matrices,
    K : (r, m, n) state-feedback gains (u = -K_j x in rule j).
    eps : 1/s (P-units), strictness margin of the diagonal inequalities, with P >= I.
    pairs : index pairs (i < j, after deduplication) that can be active together;
        default all (Gaussian memberships are never zero).
    decay_rate : also bisect for the largest certified decay rate alpha (1/s).
    decay_tol : 1/s, bisection stops when the bracket is narrower than this.
    solvers : cvxpy solver names tried in order.
    dedupe : remove identical rules first (the paper's nine points hold hover thrice).
    state_scale : (n,) positive, optional. Test in scaled states z = x / state_scale
        (G -> S^-1 G S, S = diag(state_scale)). The answer is invariant in exact
        arithmetic; this is a check on the solvers' numerical conditioning.

    Returns
    -------
    PDCStabilityResult
    """
    A, B, K = (np.asarray(a, dtype=float) for a in (A, B, K))
    idx = unique_rules(A, B, K) if dedupe else np.arange(len(A))
    A, B, K = A[idx], B[idx], K[idx]
    r = len(A)
    diag, cross = pdc_lmi_matrices(A, B, K, pairs)
    if state_scale is not None:
        S = np.asarray(state_scale, dtype=float)
        if S.shape != (A.shape[1],) or not np.all(S > 0):
            raise ParameterError(f"state_scale must be {A.shape[1]} positive numbers, "
                                 f"got shape {S.shape}")
        diag = diag * S[None, None, :] / S[None, :, None]
        cross = cross * S[None, None, :] / S[None, :, None]
    n_lmis = len(diag) + len(cross)
    try:
        import cvxpy as cp  # optional extra "lmi"
    except ImportError:
        return PDCStabilityResult(
            feasible=None, solver="none", n_rules=r, n_lmis=n_lmis, min_eig_P=None,
            max_lmi_eig=None, decay_rate=None,
            message="cvxpy is not installed, so the PDC LMI test was skipped; install the "
                    "optional extra: pip install 'quadformation[lmi]'")

    problem = _LmiProblem(cp, diag, cross, eps)
    feasible, solver, P = problem.solve(0.0, solvers)
    mats = np.concatenate([diag, cross])
    if not feasible and decay_rate_bracket(mats)[0] > eps:
        # P = I certifies in closed form, whatever the solver said
        feasible, solver, P = True, "closed form (P = I)", np.eye(A.shape[1])

    alpha = None
    P_best = P
    if decay_rate:
        lo, hi = decay_rate_bracket(mats)
        # lo is feasible by construction (P = I); keep a P for it, then bisect.
        P_best = np.eye(A.shape[1]) if P is None else P
        if feasible:
            lo = max(lo, 0.0)
        elif feasible is False:
            hi = min(hi, 0.0)
        while hi - lo > decay_tol:
            mid = 0.5 * (lo + hi)
            ok, _, Pm = problem.solve(mid, solvers)
            if ok:
                lo, P_best = mid, Pm
            else:  # infeasible or unclear: stay conservative
                hi = mid
        alpha = lo
        if feasible is None:
            # The bisection settles what the alpha = 0 solve could not.
            feasible = bool(alpha > decay_tol)

    P_report = P if P is not None else P_best
    min_eig = max_eig = None
    if P_report is not None:
        min_eig = float(np.linalg.eigvalsh(P_report).min())
        max_eig = float(_lyap_eigs(mats, P_report).max())

    what = (f"{r} distinct rules, {len(diag)} diagonal and {len(cross)} pair LMIs "
            f"(n = {A.shape[1]})")
    rate = "" if alpha is None else f"; best certified decay rate {alpha:.4g} 1/s"
    if feasible:
        msg = f"feasible: a common quadratic Lyapunov function exists for {what}{rate}"
    elif feasible is False:
        msg = (f"infeasible: no common quadratic Lyapunov function for {what}{rate}. "
               "This sufficient condition fails; it does not show instability.")
    else:
        msg = f"undecided: the solvers ({solver}) gave no clear answer for {what}{rate}"
    return PDCStabilityResult(feasible=feasible, solver=solver, n_rules=r, n_lmis=n_lmis,
                              min_eig_P=min_eig, max_lmi_eig=max_eig, decay_rate=alpha,
                              message=msg)


def check_design(model, gains, **kwargs) -> PDCStabilityResult:
    """:func:`check_pdc_stability` of a T-S model and its LQR gains.

    With integral action (``gains.K`` of 15 columns, ``design_lqr(..., integral=True)``)
    the test is of the augmented loop: A_i, B_i with the three position-error integrators
    (:func:`quadformation.laws.pdc.law.augment`), G_ij = A_aug,i - B_aug,i K_j.

    Parameters
    ----------
    model : quadformation.fuzzy.TSModel
    gains : quadformation.laws.pdc.law.Gains
    **kwargs : passed on to :func:`check_pdc_stability`.
    """
    A, B = model.local.A, model.local.B
    if gains.K.shape[2] != A.shape[2]:
        from quadformation.laws.pdc.law import augment

        A, B = augment(A, B)
    return check_pdc_stability(A, B, gains.K, **kwargs)
