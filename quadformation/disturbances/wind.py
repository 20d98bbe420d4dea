"""Wind: mean wind, discrete 1 - cos gusts and Dryden turbulence (MIL-F-8785C), as a
table of the wind at each drone and control update; and the body-drag closed forms."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.signal

from quadformation.config.disturbances import DrydenParams, WindSection, dryden_params
from quadformation.config.vehicle import QuadrotorParams
from quadformation.errors import ParameterError


def dryden_transfer_function(sigma: float, length: float, airspeed: float, component: str
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (in s, highest power first) of a Dryden shaping filter.

    H_u(s) = sigma sqrt(2 L / (pi V)) / (1 + (L / V) s) and, for v and w,
    H(s) = sigma sqrt(L / (pi V)) (1 + sqrt(3) (L / V) s) / (1 + (L / V) s)^2
    (MIL-F-8785C). Driven by white noise of intensity pi (two-sided PSD 1/2 per rad/s), the
    output has the one-sided PSD :func:`dryden_psd` and variance sigma^2.
    """
    a = length / airspeed
    if component == "u":
        return np.array([sigma * math.sqrt(2.0 * a / math.pi)]), np.array([a, 1.0])
    if component in ("v", "w"):
        c = sigma * math.sqrt(a / math.pi)
        return np.array([math.sqrt(3.0) * a * c, c]), np.array([a * a, 2.0 * a, 1.0])
    raise ParameterError(f"Dryden component {component!r}: accepted values are 'u', 'v', 'w'")


def dryden_psd(omega: np.ndarray, sigma: float, length: float, airspeed: float,
               component: str) -> np.ndarray:
    """One-sided Dryden power spectral density in time frequency.

    Parameters
    ----------
    omega : (K,) rad/s, angular frequencies >= 0.
    sigma : m/s, RMS intensity.  length : m, scale length.  airspeed : m/s, V.
    component : "u" (longitudinal) or "v" / "w" (lateral, vertical).

    Returns
    -------
    (K,) (m/s)^2 / (rad/s); its integral over [0, inf) is sigma^2. The PSD per Hz is
    ``2 pi dryden_psd(2 pi f, ...)``.
    """
    x = np.asarray(omega, dtype=float) * length / airspeed
    base = sigma**2 * length / (math.pi * airspeed)
    if component == "u":
        return 2.0 * base / (1.0 + x**2)
    if component in ("v", "w"):
        return base * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    raise ParameterError(f"Dryden component {component!r}: accepted values are 'u', 'v', 'w'")


def _psd_sqrt(cov: np.ndarray) -> np.ndarray:
    """A square root S of a symmetric positive semi-definite matrix, S S^T = cov."""
    w, v = np.linalg.eigh((cov + cov.T) / 2.0)
    return v * np.sqrt(np.clip(w, 0.0, None))


def dryden_discrete(params: DrydenParams, dt: float) -> tuple[np.ndarray, ...]:
    """Exact discretization of the three Dryden shaping filters at the period dt.

    The filters (u: 1 state, v and w: 2 states each) are stacked into one 5-state model
    ``x_{k+1} = Ad x_k + Sq e_k``, ``y_k = C x_k`` with e_k standard normal, where Ad =
    exp(A dt) and Sq Sq^T = integral_0^dt exp(A s) B pi B^T exp(A^T s) ds (Van Loan's
    method): the samples y_k have exactly the covariance of the continuous process at the
    times k dt, so their variance is sigma^2 at any dt.

    Returns
    -------
    Ad : (5, 5)  state transition.
    Sq : (5, 5)  square root of the discrete process-noise covariance.
    C : (3, 5)   output map to (u, v, w), m/s.
    S0 : (5, 5)  square root of the stationary state covariance (start the draw stationary).
    """
    n_states = (1, 2, 2)
    A = np.zeros((5, 5))
    B = np.zeros((5, 3))
    C = np.zeros((3, 5))
    i = 0
    for k, (comp, sigma, length) in enumerate(zip("uvw", params.sigmas, params.lengths)):
        # The filter is linear in sigma: build it for sigma = 1 (a zero sigma would leave
        # tf2ss a zero numerator) and scale its output.
        num, den = dryden_transfer_function(1.0, float(length), params.airspeed, comp)
        a, b, c, _ = scipy.signal.tf2ss(num, den)
        m = n_states[k]
        A[i:i + m, i:i + m], B[i:i + m, k], C[k, i:i + m] = a, b[:, 0], sigma * c[0]
        i += m
    Qc = math.pi * B @ B.T
    n = A.shape[0]
    van_loan = scipy.linalg.expm(np.block([[-A, Qc], [np.zeros((n, n)), A.T]]) * dt)
    Ad = van_loan[n:, n:].T
    Qd = Ad @ van_loan[:n, n:]
    P = scipy.linalg.solve_continuous_lyapunov(A, -Qc)
    return Ad, _psd_sqrt(Qd), C, _psd_sqrt(P)


def turbulence_axes(mean: np.ndarray) -> np.ndarray:
    """(3, 3) columns: the world directions of the turbulence components u, v, w.

    u along the horizontal mean wind (world x when the mean wind has no horizontal part),
    v horizontal, 90 deg to the left of u, w world up.
    """
    horiz = np.array([mean[0], mean[1], 0.0], dtype=float)
    norm = np.linalg.norm(horiz)
    e_u = horiz / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
    e_w = np.array([0.0, 0.0, 1.0])
    return np.column_stack([e_u, np.cross(e_w, e_u), e_w])


def dryden_series(params: DrydenParams, n_samples: int, dt: float, n_fields: int,
                  rng: np.random.Generator) -> np.ndarray:
    """Stationary Dryden turbulence samples (u, v, w) at the period dt.

    Parameters
    ----------
    params : resolved intensities and length scales.
    n_samples : T, number of samples (the first at t = 0, drawn from the stationary law).
    dt : s, sampling period.
    n_fields : F, independent fields drawn.
    rng : the wind generator; draws (F, 5) then (T - 1, F, 5) standard normals.

    Returns
    -------
    (T, F, 3) m/s, components along the turbulence axes (u, v, w).
    """
    # With one sample only the stationary law is used; dt then does not matter.
    Ad, Sq, C, S0 = dryden_discrete(params, dt if n_samples > 1 else 1.0)
    x = rng.standard_normal((n_fields, 5)) @ S0.T
    states = np.empty((n_samples, n_fields, 5))
    states[0] = x
    if n_samples > 1:
        drive = rng.standard_normal((n_samples - 1, n_fields, 5)) @ Sq.T
        AdT = Ad.T
        for k in range(1, n_samples):
            x = x @ AdT + drive[k - 1]
            states[k] = x
    return states @ C.T


def gust_profile(t: np.ndarray, start: float, duration: float, amplitude: float) -> np.ndarray:
    """Speed of one 1 - cos gust: (A / 2) (1 - cos(2 pi (t - t0) / D)) on [t0, t0 + D].

    Parameters
    ----------
    t : (T,) s.  start : t0, s.  duration : D, s.  amplitude : A, m/s (the peak, at t0 + D/2).

    Returns
    -------
    (T,) m/s, zero outside the gust.
    """
    t = np.asarray(t, dtype=float)
    s = (t - start) / duration
    inside = (s >= 0.0) & (s <= 1.0)
    return np.where(inside, 0.5 * amplitude * (1.0 - np.cos(2.0 * np.pi * s)), 0.0)


def _uniform_period(t: np.ndarray) -> float:
    if t.ndim != 1 or len(t) == 0:
        raise ParameterError(f"wind table times: expected a non-empty (T,) array, got shape "
                             f"{t.shape}")
    if len(t) == 1:
        return math.nan
    steps = np.diff(t)
    dt = float(steps[0])
    if dt <= 0 or not np.allclose(steps, dt, rtol=1e-9, atol=1e-12):
        raise ParameterError("wind table times: expected increasing, evenly spaced control "
                             f"times; steps range from {steps.min():g} to {steps.max():g} s")
    return dt


def wind_table(cfg: WindSection, t: np.ndarray, n_drones: int, rng: np.random.Generator
               ) -> np.ndarray:
    """Wind velocity of every drone at the control times: mean + gusts + turbulence.

    Parameters
    ----------
    cfg : the ``[wind]`` section.
    t : (T,) s, evenly spaced control-update times.
    n_drones : N, leader first.
    rng : the "wind" generator of :func:`feature_generators`; not drawn from unless
        turbulence is on.

    Returns
    -------
    (T, N, 3) float64, m/s, world frame. Gusts act on the whole formation at once; with
    ``field = 'shared'`` the N columns are equal. A section at zero level gives
    ``np.zeros((T, N, 3))``.
    """
    t = np.asarray(t, dtype=float)
    dt = _uniform_period(t)
    out = np.zeros((len(t), n_drones, 3))
    if not cfg.active:
        return out
    mean = np.asarray(cfg.mean, dtype=float)
    out += mean
    for start, duration, amplitude, direction in zip(cfg.gust_start, cfg.gust_duration,
                                                     cfg.gust_amplitude, cfg.gust_direction):
        unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        out += (gust_profile(t, start, duration, amplitude)[:, None] * unit)[:, None, :]
    params = dryden_params(cfg)
    if params is not None and params.sigmas.any():
        n_fields = 1 if cfg.field == "shared" else n_drones
        uvw = dryden_series(params, len(t), dt, n_fields, rng)
        out += uvw @ turbulence_axes(mean).T
    return out


# --- body drag (closed forms for tests and docs) -----------------------------------

def body_drag_force(v_rel_body: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Quadratic drag force -1/2 rho C_d A |v_rel| v_rel (closed form).

    Parameters
    ----------
    v_rel_body : (..., 3) m/s, air-relative velocity v - v_wind in the body frame.
    params : the drone's drag areas ``drag_area_*`` (body axes) and ``air_density``
        (assumed values: docs/disturbances.md).

    Returns
    -------
    (..., 3) N, body frame; opposes v_rel.
    """
    v = np.asarray(v_rel_body, dtype=float)
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    return -0.5 * params.air_density * np.asarray(params.drag_area) * speed * v


def steady_drag(wind_speed: float | np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Drag force magnitude 1/2 rho C_d A_x V^2 on a level drone at rest in a wind V, N.

    The wind is taken along body x (C_d A_y = C_d A_x for the symmetric default).
    """
    v = np.asarray(wind_speed, dtype=float)
    return 0.5 * params.air_density * params.drag_area_x * v * v


def hover_tilt(wind_speed: float | np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Tilt a drone needs to hold its position in a steady horizontal wind, rad.

    atan(F / (m g)) with F = :func:`steady_drag`: thrust T balances m g vertically and the
    drag horizontally. Exact when the drag area does not change as the drone tilts
    (C_d A_z = C_d A_x); with a larger C_d A_z the tilted drone meets more drag, by a
    relative (C_d A_z / C_d A_x - 1) sin^2(tilt): 1.6 % at the 7 deg of a 10 m/s wind.
    """
    return np.arctan2(steady_drag(wind_speed, params), params.mass * params.gravity)
