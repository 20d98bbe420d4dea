"""Signed distances from a point to the obstacle primitives, in closed form, compiled.

Each primitive has a vertical axis and a yaw (:mod:`quadformation.config.obstacles`); sizes
are MuJoCo's half-sizes. :func:`signed_distance_of` is the one implementation (a kernel,
runnable un-compiled) that the collision checks, the clearance metric, the followers'
sensing and the safety filter's obstacle constraints all call; ``tests/test_obstacles.py``
holds it to MuJoCo's own geometry distance (``mujoco.mj_geomDistance``).

The distance is to the surface: positive outside, negative inside (minus the depth to the
nearest face), returned with its gradient, the outward unit normal at the nearest surface
point (world frame).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadformation.jit import kernel

#: Kind codes of the compiled table (the order of quadformation.config.obstacles.KINDS).
BOX, CYLINDER, SPHERE, CAPSULE = 0, 1, 2, 3


class ObstacleTable(NamedTuple):
    """The obstacles as the compiled code reads them (M obstacles; arrays may be longer, as
    batched worlds' tables are padded: only the first ``count`` rows are obstacles)."""

    kind: np.ndarray  #: (M,) int64, BOX | CYLINDER | SPHERE | CAPSULE
    pos: np.ndarray  #: (M, 3) m, centre, world frame
    size: np.ndarray  #: (M, 3) m, MuJoCo half-sizes (unused entries 0)
    rot: np.ndarray  #: (M, 2) cos yaw, sin yaw
    count: int  #: obstacles in the table


def empty_table() -> ObstacleTable:
    """No obstacles."""
    return ObstacleTable(kind=np.zeros(0, dtype=np.int64), pos=np.zeros((0, 3)),
                         size=np.zeros((0, 3)), rot=np.zeros((0, 2)), count=0)


@kernel
def _box2(qx, qy):
    """Signed distance of a 2-D box whose per-axis excesses are qx, qy (|p| - half)."""
    ox, oy = max(qx, 0.0), max(qy, 0.0)
    outside = math.sqrt(ox * ox + oy * oy)
    return outside + min(max(qx, qy), 0.0)


@kernel
def signed_distance_of(px, py, pz, kind, pos, size, rot):
    """Signed distance (m) from the point (px, py, pz) to one primitive, and its outward
    unit normal there.

    Parameters
    ----------
    px, py, pz : m, world frame.
    kind : BOX | CYLINDER | SPHERE | CAPSULE.
    pos : (3,) m, the primitive's centre.  size : (3,) m, MuJoCo half-sizes.
    rot : (2,) cos yaw, sin yaw.

    Returns
    -------
    (d, nx, ny, nz) : m, and the unit normal (world frame).
    """
    c, s = rot[0], rot[1]
    dx, dy, dz = px - pos[0], py - pos[1], pz - pos[2]
    x = c * dx + s * dy  # the obstacle's frame
    y = -s * dx + c * dy
    z = dz
    lx, ly, lz = 0.0, 0.0, 0.0
    if kind == SPHERE:
        r = math.sqrt(x * x + y * y + z * z)
        d = r - size[0]
        if r > 0.0:
            lx, ly, lz = x / r, y / r, z / r
        else:
            lz = 1.0
    elif kind == CAPSULE:
        zc = min(max(z, -size[1]), size[1])
        vz = z - zc
        r = math.sqrt(x * x + y * y + vz * vz)
        d = r - size[0]
        if r > 0.0:
            lx, ly, lz = x / r, y / r, vz / r
        else:
            lx = 1.0
    elif kind == CYLINDER:
        rxy = math.sqrt(x * x + y * y)
        ux, uy = (x / rxy, y / rxy) if rxy > 0.0 else (1.0, 0.0)
        qr, qz = rxy - size[0], abs(z) - size[1]
        d = _box2(qr, qz)
        sz = 1.0 if z >= 0.0 else -1.0
        if qr > 0.0 or qz > 0.0:
            gr, gz = max(qr, 0.0), max(qz, 0.0)
            m = math.sqrt(gr * gr + gz * gz)
            lx, ly, lz = ux * gr / m, uy * gr / m, sz * gz / m
        elif qr >= qz:
            lx, ly = ux, uy
        else:
            lz = sz
    else:  # BOX
        qx, qy, qz = abs(x) - size[0], abs(y) - size[1], abs(z) - size[2]
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        outside = math.sqrt(ox * ox + oy * oy + oz * oz)
        inner = min(max(qx, max(qy, qz)), 0.0)
        d = outside + inner
        sx = 1.0 if x >= 0.0 else -1.0
        sy = 1.0 if y >= 0.0 else -1.0
        sz = 1.0 if z >= 0.0 else -1.0
        if outside > 0.0:
            lx, ly, lz = sx * ox / outside, sy * oy / outside, sz * oz / outside
        elif qx >= qy and qx >= qz:
            lx = sx
        elif qy >= qz:
            ly = sy
        else:
            lz = sz
    return d, c * lx - s * ly, s * lx + c * ly, lz


@kernel
def nearest_obstacle(px, py, pz, table):
    """(distance, index) of the obstacle of ``table`` whose surface is nearest to the point
    (m, world frame); (inf, -1) for an empty table."""
    best, who = math.inf, -1
    for o in range(table.count):
        d = signed_distance_of(px, py, pz, table.kind[o], table.pos[o], table.size[o],
                               table.rot[o])[0]
        if d < best:
            best, who = d, o
    return best, who


@kernel
def clearance_rows(points, table, out, which):
    """The least signed distance of each point (K, 3) to the table's obstacles into
    ``out`` (K,), and the obstacle's index into ``which`` (K,) (inf, -1 without obstacles)."""
    for k in range(points.shape[0]):
        out[k], which[k] = nearest_obstacle(points[k, 0], points[k, 1], points[k, 2], table)


@kernel
def collision_of(x, table, radius, ground):
    """The first collision of a formation's drones, from their paper states x (N, 12):
    (drone, other) with other = j >= 0 an obstacle of the table its envelope (a sphere of
    ``radius`` m) touches, -2 - j another drone j whose envelope it touches, -1 the ground
    (its centre below ``ground`` m); (-1, -1) when none."""
    n = x.shape[0]
    for i in range(n):
        if x[i, 10] < ground:
            return i, -1
        d, o = nearest_obstacle(x[i, 6], x[i, 8], x[i, 10], table)
        if d < radius:
            return i, o
        for j in range(i + 1, n):
            ex, ey, ez = x[i, 6] - x[j, 6], x[i, 8] - x[j, 8], x[i, 10] - x[j, 10]
            if ex * ex + ey * ey + ez * ez < 4.0 * radius * radius:
                return i, -2 - j
    return -1, -1
