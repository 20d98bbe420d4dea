"""Flocking: Olfati-Saber's alpha-lattice with gamma navigation towards the leader
(``formation.mode = "flocking"``).

Olfati-Saber (2006), "Flocking for multi-agent dynamic systems: algorithms and theory",
IEEE Trans. Autom. Control 51(3), Algorithm 2. With the sigma-norm
|z|_s = (sqrt(1 + eps |z|^2) - 1) / eps, the bump rho_h(z) (1 on [0, h), a half cosine down
to 0 on [h, 1], 0 beyond) and r_a = |r|_s, d_a = |d|_s (r = ratio d the interaction range)::

    phi(z)    = ((a + b) sigma_1(z + c) + (a - b)) / 2,  sigma_1(z) = z / sqrt(1 + z^2),
                c = |a - b| / sqrt(4 a b)
    phi_a(z)  = rho_h(z / r_a) phi(z - d_a)
    n_ij      = (q_j - q_i) / sqrt(1 + eps |q_j - q_i|^2),  a_ij = rho_h(|q_j - q_i|_s / r_a)
    u_i = sum_j phi_a(|q_j - q_i|_s) n_ij + c_v sum_j a_ij (p_j - p_i)
          - c_1 sigma_1(q_i - q_L) - c_2 (p_i - p_L)

(q positions, p velocities, sigma_1 of a vector z / sqrt(1 + |z|^2); the gamma agent is the
leader, which is an alpha neighbour too: the lattice wraps around it.) The sums run over the
follower's graph neighbours; the bump makes the proximity graph (|q_j - q_i| < r) inside it.
Theory: the collective potential's local minima are alpha-lattices (every neighbour pair at
distance d) or quasi-lattices; the velocity terms damp the flock to the leader's velocity;
the gamma pull compresses the lattice by an amount proportional to c_1 (hence a small
default). The lattice has no slots: which follower sits where, and how the lattice turns,
depends on the start. Known failures: a pair between d and r pulled by no one else may hang
near r (a quasi-lattice), and for n >= 4 the lattice is not the polygon.

The law acts in the horizontal plane (a planar flock): the altitude is the leader's
(:func:`~quadformation.formations.targets.plane_entries`).

Reference: the position-type terms (the lattice and the gamma pull), times ``gain``,
displace the follower's position reference from its own position; the velocity-type terms
displace its velocity reference from its own velocity. Tracking (p_ref, v_ref) with gains
K_p, K_v, the follower accelerates as u_i with the potential scaled by K_p gain and the
damping by K_v: Olfati-Saber's energy argument holds for any positive scales.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.formations.base import CompiledFormation
from quadformation.formations.baselines import FlockingGains
from quadformation.config.shapes import refuse_shapes
from quadformation.formations.targets import base_entries, plane_entries, scenario_slots
from quadformation.jit import kernel


class FlockingParams(NamedTuple):
    """Constants of :func:`flocking_update` (compiled as a typed tuple)."""

    d: float  #: m, lattice distance
    r: float  #: m, interaction range
    epsilon: float  #: 1/m^2
    h: float  #: -, bump plateau
    a: float  #: -
    b: float  #: -
    gain: float  #: m per unit of u's position terms
    c_v: float  #: -
    c1: float  #: -
    c2: float  #: -
    slot_times: np.ndarray  #: (S,) s (the plane's heights only: a lattice has no slots)
    slots: np.ndarray  #: (S, n, 3) m


@kernel
def sigma_norm(z2, eps):
    """|z|_s of a vector with |z|^2 = z2 (m^2)."""
    return (math.sqrt(1.0 + eps * z2) - 1.0) / eps


@kernel
def bump(z, h):
    """rho_h(z): 1 on [0, h), (1 + cos(pi (z - h) / (1 - h))) / 2 on [h, 1], else 0."""
    if z < h:
        return 1.0 if z >= 0.0 else 0.0
    if z <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))
    return 0.0


@kernel
def action(z, p):
    """phi_alpha(z) of a sigma-norm distance z."""
    r_a = sigma_norm(p.r * p.r, p.epsilon)
    d_a = sigma_norm(p.d * p.d, p.epsilon)
    c = abs(p.a - p.b) / math.sqrt(4.0 * p.a * p.b)
    s = z - d_a + c
    phi = 0.5 * ((p.a + p.b) * s / math.sqrt(1.0 + s * s) + (p.a - p.b))
    return bump(z / r_a, p.h) * phi


@kernel
def flocking_update(params, i, t, x, nbr, state, ref):
    """Reference ref (12,) of follower i from x[i] and its neighbours' rows x[nbr];
    stateless. Module docstring: the law and its reference."""
    p = params
    hears = base_entries(i, x, nbr, ref)
    r_a = sigma_norm(p.r * p.r, p.epsilon)
    fx = fy = 0.0  # position-type terms
    gx = gy = 0.0  # velocity-type terms
    for q in range(nbr.shape[0]):
        j = nbr[q]
        ex, ey = x[j, 6] - x[i, 6], x[j, 8] - x[i, 8]
        e2 = ex * ex + ey * ey
        z = sigma_norm(e2, p.epsilon)
        f = action(z, p) / math.sqrt(1.0 + p.epsilon * e2)
        fx += f * ex
        fy += f * ey
        aij = bump(z / r_a, p.h)
        gx += p.c_v * aij * (x[j, 7] - x[i, 7])
        gy += p.c_v * aij * (x[j, 9] - x[i, 9])
    if hears:
        ex, ey = x[i, 6] - x[0, 6], x[i, 8] - x[0, 8]
        s1 = 1.0 / math.sqrt(1.0 + ex * ex + ey * ey)
        fx -= p.c1 * ex * s1
        fy -= p.c1 * ey * s1
        gx += p.c2 * (x[0, 7] - x[i, 7])
        gy += p.c2 * (x[0, 9] - x[i, 9])
    ref[6] = x[i, 6] + p.gain * fx
    ref[8] = x[i, 8] + p.gain * fy
    ref[7] = x[i, 7] + gx
    ref[9] = x[i, 9] + gy
    plane_entries(i, x, nbr, p.slots, 0, ref)


def params_of(gains: FlockingGains, slot_times, slots) -> FlockingParams:
    """The kernel's constants; the lattice distance ``spacing`` times the slots' mean
    distance from the leader (the formation's radius R for its polygon)."""
    slots = np.asarray(slots, dtype=float)
    d = gains.spacing * float(np.linalg.norm(slots[0], axis=-1).mean())
    flat = np.zeros_like(slots[:1])  # the leader's plane: a lattice has no slots
    return FlockingParams(d=d, r=gains.ratio * d, epsilon=float(gains.epsilon),
                          h=float(gains.h), a=float(gains.a), b=float(gains.b),
                          gain=float(gains.gain), c_v=float(gains.c_v), c1=float(gains.c1),
                          c2=float(gains.c2), slot_times=np.zeros(1), slots=flat)


def compiled(gains: FlockingGains, slot_times, slots) -> CompiledFormation:
    """The strategy for slots (S, n, 3) m held from slot_times (S,) s on."""
    return CompiledFormation(name="flocking", update=flocking_update,
                             params=params_of(gains, slot_times, slots))


def build(sc) -> CompiledFormation:
    """The strategy of a validated scenario: its ``[flocking]`` table, the lattice distance
    from the formation's radius (``Formation.build``)."""
    refuse_shapes(sc, "forms a lattice, which has no slots")
    return compiled(sc.flocking, *scenario_slots(sc))
