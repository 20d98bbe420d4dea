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
MARKER_ALPHA = 0.55
#: The leader's path ahead, RGBA (faint dark red).
PATH_AHEAD_RGBA = (0.55, 0.1, 0.1, 0.45)
#: Waypoints of the leader's path, RGBA.
WAYPOINT_RGBA = (0.55, 0.1, 0.1, 0.3)
#: Target circle of radius R around the leader (and the inset's target polygon), RGBA.
TARGET_RGBA = (0.15, 0.15, 0.15, 0.55)


def hull_colours(scene: Scene) -> np.ndarray:
    """(N, 4) float32 RGBA of each drone's hull geom (``<name>/hull``)."""
    m = scene.model
    return np.array([m.geom_rgba[m.geom(f"{name}/hull").id] for name in scene.names],
                    dtype=np.float32)
