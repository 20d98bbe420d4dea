"""Compatibility module: the renderer lives in :mod:`quadformation.rendering`.

Every name ``quadformation.render`` offered is re-exported from there, so
``from quadformation.render import VideoOptions, render_video`` keeps working. Module
constants re-exported here are copies: to change one (e.g. in a benchmark), set it on the
``quadformation.rendering`` module that uses it.
"""

from quadformation.rendering import *  # noqa: F401,F403
from quadformation.rendering import __all__  # noqa: F401
from quadformation.rendering.cameras import (  # noqa: F401
    CAMERA_AZIMUTH, CAMERA_SMOOTHING, CHASE_ELEVATION, FIT_FILL, FRAME_MARGIN, INSET_MARGIN,
    INSET_RADII, MIN_CAMERA_DISTANCE, OVERVIEW_ELEVATION, TOP_AZIMUTH, TOP_ELEVATION,
    TRACKING_ELEVATION)
from quadformation.rendering.canvas import PLANE_RENDER_CELLS, SHADOW_MAP_SIZE  # noqa: F401
from quadformation.rendering.colours import (  # noqa: F401
    DROP_ALPHA, LINK_ALPHA, MARKER_ALPHA, PATH_AHEAD_RGBA, TARGET_RGBA, TRAIL_MIN_ALPHA,
    WAYPOINT_RGBA)
from quadformation.rendering.decoration import (  # noqa: F401
    CIRCLE_SEGMENTS, GUIDE_WIDTH_720, LINK_WIDTH_720, MARKER_HALF_HEIGHT,
    MARKER_RADIUS, PATH_AHEAD_STEP, TRAIL_SEGMENT_BUDGET, TRAIL_WIDTH_720, WAYPOINT_RADIUS,
    _Decoration)
from quadformation.rendering.canvas import FONT_SCALE_720  # noqa: F401
from quadformation.rendering.geometry import FLOOR_Z  # noqa: F401
from quadformation.rendering.timebase import _lag, _running_max, _smooth  # noqa: F401
