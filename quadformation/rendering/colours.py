"""Every colour a video draws, from one table: each drone's colour is the scene's hull colour
(:data:`quadformation.layout.DRONE_COLOURS`), and the guides' colours are named here."""

from __future__ import annotations

import numpy as np

from quadformation.scene import Scene

#: Opacity of leader-to-follower links, of drop-lines and of the oldest point of a fading
#: trail (its newest is opaque).
LINK_ALPHA = 0.6
DROP_ALPHA = 0.45
TRAIL_MIN_ALPHA = 0.1
#: Opacity of the ground marker under each drone.
MARKER_ALPHA = 0.8
#: The leader's path ahead, RGBA (faint dark red).
PATH_AHEAD_RGBA = (0.55, 0.1, 0.1, 0.45)
#: Waypoints of the leader's path, RGBA.
WAYPOINT_RGBA = (0.55, 0.1, 0.1, 0.5)
#: Target circle of radius R around the leader (and the inset's target polygon), RGBA.
TARGET_RGBA = (0.15, 0.15, 0.15, 0.55)
#: A communication graph's edge between two followers, RGBA (violet: a colour no drone and
#: no guide has; an edge to the leader is drawn in the follower's colour, as the
#: leader-follower links are), at full strength; a fading edge's opacity falls to
#: EDGE_FADED_FRACTION of it as its strength goes to 0.
EDGE_RGBA = (0.42, 0.2, 0.62, 0.7)
EDGE_FADED_FRACTION = 0.12


def hull_colours(scene: Scene) -> np.ndarray:
    """(N, 4) float32 RGBA of each drone's hull geom (``<name>/hull``)."""
    m = scene.model
    return np.array([m.geom_rgba[m.geom(f"{name}/hull").id] for name in scene.names],
                    dtype=np.float32)


#: The failing drone's mark (a ring and a tag, from the moment it diverged): magenta, a
#: colour no drone has.
FAIL_RGB = (1.0, 0.0, 1.0)
#: The wind arrow of the inset map, RGBA (dark blue).
WIND_RGBA = (0.1, 0.2, 0.65, 0.95)
#: Each follower's tick at the leader's height on its drop-line, RGBA (near black).
PLANE_TICK_RGBA = (0.05, 0.05, 0.05, 0.9)
#: The legend's entry for the waypoints: the waypoints' colour, opaque.
WAYPOINT_LEGEND_RGB = WAYPOINT_RGBA[:3]


def drone_rgb(colours: np.ndarray) -> list[tuple[float, float, float]]:
    """Each drone's RGB (0..1) from its (N, 4) RGBA: what the legend, the inset map and
    the top view paint it with."""
    return [tuple(float(v) for v in c[:3]) for c in np.asarray(colours)]
