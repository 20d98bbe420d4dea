"""Formation and tracking metrics of a run (the numbers in metrics.json).

Everything is vectorized over a run's samples: distances one drone against the drones after
it, all samples at once; the shape residual from the rigid fit of :mod:`quadformation.shapefit`.
Arrays inside are component-first, (3, n, T): each coordinate of each drone one contiguous
row over the samples.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from quadformation.disturbances import plant_params
from quadformation.geometry import polygon_offsets
from quadformation.layout import PHI, POS, ROTOR_RADIUS, THETA
from quadformation.results import SimResult
from quadformation.shapefit import (FIT_ROUNDS, RigidFit, _assign, _fit, _rotations,  # noqa: F401
                                    _Shape, _spread, _squared_norm, largest_coordinate,
                                    neighbour_spread, rigid_fit)

#: rad: margin of the candidate test in :func:`max_tilt_deg`, far above rounding.
TILT_MARGIN = 1e-6
#: The log arrays :func:`compute_metrics` reads (besides the times): a flight flown only
#: for its metrics keeps just these (:func:`quadformation.batch.simulate_batch`'s ``read``).
#: Of the references it reads the leader's only, :attr:`SimResult.leader_reference`, which
#: an unkept ``ref`` leaves in the result as the flight's input table.
LOG_READ = frozenset({"state", "saturated", "u"})
#: Control updates whose metrics are computed at once (1049 s at 250 Hz; about 100 MB of
#: work arrays for 4 drones): a longer run's log, e.g. memory-mapped from disk, is read
#: in pieces of this many and their extremes, sums and counts combined. The extremes are
#: the same bits; the RMS values differ from one whole-array mean by the order of the
#: summation only (below 1e-15 relative: every term is a square; tests/test_long_runs.py).
CHUNK = 1 << 18


#: The fields of :class:`Metrics` that time the machine, not the flight: the rest are equal
#: for equal flights.
WALL_CLOCK = ("wall_time_s", "realtime_factor")


@dataclass(frozen=True)
class Metrics:
    """Scalar metrics of a run; distances in m, angles in deg, times in s.

    Attributes
    ----------
    status : "completed", "diverged" or "interrupted".
    leader_final_error_m : |p_0(T) - goal| for waypoint paths that the run outlasted;
        otherwise (a sinusoid, a run shorter than its path) |p_0(T) - r(T)|.
    leader_tracking_rmse_m : RMS over the run of |p_0 - r_0|.
    formation_radius_error_m : max over followers and over the final window of |r_0i - R|.
    neighbour_distance_error_m : max over followers and the final window of |distance to
        the nearest other follower - d|; NaN (null in JSON) with a single follower.
    shape_residual_rms_m, shape_residual_max_m : the residual of the best rigid fit of the
        followers onto the target shape (:func:`rigid_fit`: rotation about the leader and
        matching of followers to vertices; the regular polygon of radius R, or the offsets
        in offsets mode), RMS over followers at each sample; then RMS and max over the final
        window. Zero only for the right shape at the right size.
    neighbour_spread_m : max over the final window of (longest - shortest) distance between
        followers matched to adjacent vertices by that fit; NaN with fewer than 3 followers.
    radius_error_worst_m, radius_error_rms_m : max and RMS over the whole flight and all
        followers of r_0i - R.
    neighbour_error_worst_m, neighbour_error_rms_m : the same for the nearest-follower
        distance minus d; NaN with a single follower.
    min_separation_m : smallest distance between any two drones over the whole run.
    min_altitude_m : lowest z of any drone's centre over the whole run.
    contact_possible : True when, at some sample, a drone's bounding sphere (arm plus rotor
        radius, :data:`~quadformation.layout.ROTOR_RADIUS`) reached the floor or another's:
        a contact could have happened. With ``sim.contacts = "off"`` it would have gone
        unnoticed; this flags the sample instead.
    max_tilt_deg : largest tilt (angle between body z and world z) of any drone.
    rotor_saturation_fraction : fraction of rotor commands (samples x drones x 4) that
        the mixer saturated.
    final_window_s, sim_time_s, wall_time_s, realtime_factor : as named
        (realtime_factor = sim_time_s / wall_time_s).
    radius_m, neighbour_distance_m, n_followers : the formation's targets.
    preflight_max_eig : 1/s, with control.preflight = "warn" (pdc, lqr): the largest real
        part of the design's blend linearized at hover at the leader's heading (> -0.1: the
        pre-flight check would have refused it); absent from :meth:`as_dict` otherwise.
    convergence_time_s, hausdorff_m, edge_length_error_max, min_connectivity, near_miss_s,
    control_effort, isolated_followers : the formation-control literature's metrics,
        defined in :mod:`quadformation.formation_metrics` (formation error: the slot error
        to the target shape; convergence below 5 cm); None (null in JSON) where there is
        nothing to measure (a formation that never converged, no links between followers,
        no follower).
    """

    status: str
    leader_final_error_m: float
    leader_tracking_rmse_m: float
    formation_radius_error_m: float
    neighbour_distance_error_m: float
    shape_residual_rms_m: float
    shape_residual_max_m: float
    neighbour_spread_m: float
    radius_error_worst_m: float
    radius_error_rms_m: float
    neighbour_error_worst_m: float
    neighbour_error_rms_m: float
    min_separation_m: float
    min_altitude_m: float
    contact_possible: bool
    max_tilt_deg: float
    rotor_saturation_fraction: float
    final_window_s: float
    sim_time_s: float
    wall_time_s: float
    realtime_factor: float
    radius_m: float
    neighbour_distance_m: float
    n_followers: int
    preflight_max_eig: float | None = None
    convergence_time_s: float | None = None
    hausdorff_m: float | None = None
    edge_length_error_max: float | None = None
    min_connectivity: float | None = None
    near_miss_s: float = 0.0
    control_effort: float = 0.0
    isolated_followers: str = ""

    def __post_init__(self):
        # numpy scalars (np.float64, np.bool_, np.int64) become the Python floats, bools and
        # ints the fields are declared as: the same values, plain in JSON, rows and prints
        for f in dataclasses.fields(self):
            plain = _PLAIN_TYPES.get(f.type)
            value = getattr(self, f.name)
            if plain is not None and value is not None:  # "float | None": None stays None
                object.__setattr__(self, f.name, plain(value))

    def as_dict(self) -> dict:
        """The metrics by name; ``preflight_max_eig`` only when it was recorded."""
        out = dataclasses.asdict(self)
        if out["preflight_max_eig"] is None:
            del out["preflight_max_eig"]
        return out


#: Declared field type (a string under ``from __future__ import annotations``) -> its type.
_PLAIN_TYPES = {"float": float, "bool": bool, "int": int, float: float, bool: bool, int: int,
                "float | None": float}


def bounding_radius(arm_length: float) -> float:
    """m, radius of the sphere about a drone's centre that holds its frame and rotors."""
    return arm_length + ROTOR_RADIUS


# --- distances -------------------------------------------------------------------------
def _coordinates(pos: np.ndarray) -> np.ndarray:
    """(3, N, T) m: positions (T, N, 3) with each drone's coordinate a contiguous row."""
    return np.ascontiguousarray(np.transpose(pos, (2, 1, 0)))


def _squared_distances_from(c: np.ndarray, i: int) -> np.ndarray:
    """(N - 1 - i, T) m^2 from drone i to each later drone; c: (3, N, T).

    Summed x, y, z in that order, as ``np.linalg.norm`` does, so that the square roots are
    its norms bit for bit.
    """
    return _squared_norm(c[:, i + 1:] - c[:, i:i + 1])


def _nearest_squared(c: np.ndarray) -> np.ndarray:
    """(N, T) m^2 from each drone to its nearest other drone (inf if N = 1); c: (3, N, T)."""
    N, T = c.shape[1:]
    nearest = np.full((N, T), np.inf)
    for i in range(N - 1):  # each pair once: drone i against the drones after it
        d2 = _squared_distances_from(c, i)
        np.minimum(nearest[i], d2.min(axis=0), out=nearest[i])
        np.minimum(nearest[i + 1:], d2, out=nearest[i + 1:])
    return nearest


def pairwise_distances(pos: np.ndarray) -> np.ndarray:
    """(T, N, N) m distances, +inf on the diagonal. pos: (T, N, 3)."""
    c = _coordinates(pos)
    N, T = c.shape[1:]
    dist = np.full((T, N, N), np.inf)
    for i in range(N - 1):
        dist[:, i, i + 1:] = dist[:, i + 1:, i] = np.sqrt(_squared_distances_from(c, i)).T
    return dist


def leader_distances(pos: np.ndarray) -> np.ndarray:
    """(T, n) m: each follower's distance to the leader."""
    return np.sqrt(_squared_distances_from(_coordinates(pos), 0)).T


def nearest_follower_distances(pos: np.ndarray) -> np.ndarray:
    """(T, n) m: each follower's distance to its nearest other follower (inf if n = 1)."""
    return np.sqrt(_nearest_squared(_coordinates(pos[:, 1:]))).T


def target_shape(res: SimResult) -> np.ndarray:
    """(n, 3) m: the shape the followers should hold around the leader: the strategy's own
    (its Formation's ``target``: the offsets in offsets mode), else the regular polygon of
    radius R."""
    sc = res.scenario
    target = sc.strategy.target
    if target is not None:
        return np.asarray(target(sc), dtype=float).reshape(-1, 3)
    return polygon_offsets(sc.formation.radius, res.n_drones - 1)


def tilt_deg(state: np.ndarray) -> np.ndarray:
    """Tilt (..., ) deg of paper states (..., 12): acos(cos phi cos theta)."""
    return _tilt_deg(state[..., PHI], state[..., THETA])


def _tilt_deg(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    return np.rad2deg(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0)))


def max_tilt_deg(phi: np.ndarray, theta: np.ndarray) -> float:
    """deg: the largest tilt of roll and pitch angles phi, theta (...) rad, the cosines
    taken only where it can be.

    While every |phi|, |theta| <= m < pi/2, cos(phi) cos(theta) lies between
    cos(|phi| + |theta|) and cos(max(|phi|, |theta|)), so the least of them (the largest
    tilt) is at most cos(m), and only samples with |phi| + |theta| >= m can hold it.
    """
    a, b = np.abs(phi), np.abs(theta)
    m = np.maximum(a.max(), b.max())
    if m < np.pi / 2:  # False for NaN: then every sample
        a += b
        near = a >= m - TILT_MARGIN
        phi, theta = phi[near], theta[near]
    return float(_tilt_deg(phi, theta).max())


def compute_metrics(res: SimResult) -> Metrics:
    """The metrics of a run (see :class:`Metrics`). A diverged run's huge or non-finite
    values give inf or NaN metrics, without floating-point warnings."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _compute_metrics(res)


def _abs_max(a: np.ndarray) -> float:
    """max |a| (NaN if a holds one), without an array of |a|."""
    return float(np.maximum(a.max(), -a.min()))


def _chunks(start: int, stop: int) -> list[slice]:
    """Rows start..stop in pieces of at most :data:`CHUNK` (one piece when they fit)."""
    return [slice(k, min(k + CHUNK, stop)) for k in range(start, stop, CHUNK)]


def _columns(res: SimResult, rows: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi, theta (N, rows) rad and positions c (3, N, rows) m of the given rows."""
    columns = np.empty((5, res.n_drones, rows.stop - rows.start))
    for row, k in zip(columns, (PHI, THETA, *POS)):
        row[:] = res.state[rows, :, k].T
    return columns[0], columns[1], columns[2:]


def _largest(values) -> float:
    """The largest of per-piece values (NaN if one is)."""
    return float(np.max(np.array(values, dtype=float)))


def _mean_of(sums, count: int) -> float:
    """The mean from per-piece sums (np.mean's bits when there is one piece: np.mean is
    np.sum divided by the count)."""
    return float(np.sum(np.array(sums, dtype=float)) / count)


def _compute_metrics(res: SimResult) -> Metrics:
    sc = res.scenario
    T = len(res.t)
    R, d = sc.formation.radius, sc.d
    window = min(sc.sim.final_window, res.sim_time_s)
    w0 = int(np.searchsorted(res.t, res.t[-1] - window - 1e-9))  # t ascending
    path = sc.leader_path()
    goal = path.final_position
    last = res.state[-1, 0, POS]
    if goal is not None and res.t[-1] >= path.end_time:
        final_err = float(np.linalg.norm(last - goal))
    else:  # a sinusoid, or a run that ended before the path did
        final_err = float(np.linalg.norm(last - path.at(res.t[-1]).pos))
    n = res.n_drones - 1
    nan = float("nan")
    # the whole flight, piece by piece: extremes, sums and counts of each piece
    track, tilt, min_z, saturated = [], [], [], 0
    pair_min2 = np.full(T, np.inf)  # m^2, each sample's closest pair of drones
    near2, r_win, r_all, r_sq, nn_win, nn_all, nn_sq, largest = ([] for _ in range(8))
    for rows in _chunks(0, T):
        phi, theta, c = _columns(res, rows)
        w = slice(max(w0 - rows.start, 0), None)             # the final window's part
        in_window = rows.stop > w0
        tr = _squared_norm(c[:, 0] - res.leader_reference[rows, POS].T)
        track.append(np.sum(np.square(np.sqrt(tr, out=tr), out=tr)))  # |p_0 - r_0|^2
        tilt.append(max_tilt_deg(phi, theta))
        min_z.append(c[2].min())
        saturated += np.count_nonzero(res.saturated[rows])
        if n == 0:
            continue
        to_leader2, nearest2 = _squared_distances_from(c, 0), _nearest_squared(c[:, 1:])
        pair_min2[rows] = np.minimum(to_leader2.min(axis=0), nearest2.min(axis=0))
        near2.append(np.minimum(to_leader2.min(), nearest2.min()))
        r_err = np.sqrt(to_leader2, out=to_leader2)          # (n, rows)
        r_err -= R
        r_all.append(_abs_max(r_err))
        nn = np.sqrt(nearest2, out=nearest2)
        nn -= d
        if in_window:
            r_win.append(_abs_max(r_err[:, w]))
            largest.append(largest_coordinate(c[:, 1:, w] - c[:, :1, w]))
        r_sq.append(np.sum(np.square(r_err, out=r_err)))
        if n > 1:  # else no neighbour
            nn_all.append(_abs_max(nn))
            if in_window:
                nn_win.append(_abs_max(nn[:, w]))
            nn_sq.append(np.sum(np.square(nn, out=nn)))
    spread = nan
    if n > 0:
        min_sep = float(np.sqrt(np.min(np.array(near2))))
        radius_err, r_worst = _largest(r_win), _largest(r_all)
        r_rms = float(np.sqrt(_mean_of(r_sq, n * T)))
        nn_err = _largest(nn_win) if n > 1 else nan
        nn_worst = _largest(nn_all) if n > 1 else nan
        nn_rms = float(np.sqrt(_mean_of(nn_sq, n * T))) if n > 1 else nan
        # the final window's rigid fit, piece by piece at the scale of the whole window
        shape = _Shape.of(target_shape(res))
        scale = _largest(largest)
        residual_sq, residual_max, spreads = [], [], []
        for rows in _chunks(w0, T):
            c = _columns(res, rows)[2]
            rel = c[:, 1:] - c[:, :1]                        # (3, n, rows)
            residual, _, vertex = _fit(rel, shape, largest=scale)
            residual_sq.append(np.sum(residual**2))
            residual_max.append(residual.max())
            if n > 2:
                spreads.append(_spread(rel, vertex, shape.ring).max())
        shape_rms = float(np.sqrt(_mean_of(residual_sq, T - w0)))
        shape_max = _largest(residual_max)
        if n > 2:
            spread = _largest(spreads)
    else:
        radius_err = nn_err = 0.0
        shape_rms = shape_max = r_worst = r_rms = nn_worst = nn_rms = 0.0
        min_sep = float("inf")
    wall = res.wall_time_s
    min_z = float(np.min(np.array(min_z)))
    reach = bounding_radius(plant_params(sc.quadrotor, sc.plant).arm_length)
    from quadformation.formation_metrics import formation_measures

    measures = formation_measures(res, target_shape(res), w0=w0, near_rows=pair_min2,
                                  contact=2 * reach)
    return Metrics(
        status=res.status,
        leader_final_error_m=final_err,
        leader_tracking_rmse_m=float(np.sqrt(_mean_of(track, T))),
        formation_radius_error_m=radius_err,
        neighbour_distance_error_m=nn_err,
        shape_residual_rms_m=shape_rms,
        shape_residual_max_m=shape_max,
        neighbour_spread_m=spread,
        radius_error_worst_m=r_worst,
        radius_error_rms_m=r_rms,
        neighbour_error_worst_m=nn_worst,
        neighbour_error_rms_m=nn_rms,
        min_separation_m=min_sep,
        min_altitude_m=min_z,
        contact_possible=bool(min_z < reach or min_sep < 2 * reach),
        max_tilt_deg=_largest(tilt),
        rotor_saturation_fraction=saturated / res.saturated.size,
        final_window_s=float(window),
        sim_time_s=res.sim_time_s,
        wall_time_s=float(wall),
        realtime_factor=float(res.sim_time_s / wall) if wall > 0 else float("inf"),
        radius_m=float(R),
        neighbour_distance_m=float(d),
        n_followers=int(n),
        preflight_max_eig=_preflight_max_eig(sc),
        **measures,
    )


def _preflight_max_eig(sc) -> float | None:
    """1/s, the pre-flight check's value for a pdc / lqr run flown with
    control.preflight = 'warn' (None otherwise)."""
    if sc.control.preflight != "warn":
        return None
    from quadformation.laws.pdc.design import preflight_max_eig

    return preflight_max_eig(sc)
