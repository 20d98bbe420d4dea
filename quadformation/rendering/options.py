"""The ``[video]`` options of a run: :class:`VideoOptions`, its field factory and its validator.

Kept verbatim here (with the camera and preset names they accept) so the configuration layer
can replace this one module.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from quadformation.errors import ParameterError

#: Camera modes of :class:`VideoOptions` (module docstring).
CAMERAS = ("composite", "chase", "tracking", "overview", "top")
#: x264 presets, fastest first (``VideoOptions.preset``).
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow",
                "slower", "veryslow")


def _opt(default, unit: str, doc: str, *, kind: str = "float", choices=None, gt=None,
         ge=None, le=None):
    """A :class:`VideoOptions` field with the schema metadata the scenario loader reads
    (the same keys as ``scenario._f``: unit, doc, kind, choices, gt, ge, le)."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "kind": kind,
                                            "choices": choices, "gt": gt, "ge": ge, "le": le})


def _check_option(name: str, value, meta) -> None:
    """Raise ParameterError unless ``value`` fits the field's schema metadata."""
    kind, unit = meta["kind"], meta["unit"]
    unit_txt = f" ({unit})" if unit and unit != "-" else ""

    def bad(expected: str):
        raise ParameterError(f"video {name} = {value!r}: expected {expected}{unit_txt}")

    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            bad("true or false")
        return
    if kind == "str":
        if value not in meta["choices"]:
            bad(f"one of {', '.join(map(repr, meta['choices']))}")
        return
    if kind == "int" and (isinstance(value, (bool, np.bool_))
                          or not isinstance(value, (int, np.integer))):
        bad("a whole number")
    if kind == "float" and (isinstance(value, (bool, np.bool_))
                            or not isinstance(value, (int, float, np.integer, np.floating))
                            or not math.isfinite(value)):
        bad("a finite number")
    for bound, ok, text in (("gt", lambda v, b: v > b, ">"), ("ge", lambda v, b: v >= b, ">="),
                            ("le", lambda v, b: v <= b, "<=")):
        if meta[bound] is not None and not ok(value, meta[bound]):
            bad(f"a value {text} {meta[bound]}")


@dataclass(frozen=True)
class VideoOptions:
    """How a run is rendered: the ``[video]`` section of a scenario, field for field.

    Every field carries its schema (unit, meaning, kind, accepted values, bounds) as
    metadata: the scenario loader checks ``[video]`` keys against it and
    ``scenarios/README.md`` documents them from it. Constructing one checks every value
    and raises :class:`~quadformation.errors.ParameterError` naming the field.
    """

    width: int = _opt(1280, "px", "video width (even, for H.264 with yuv420p; at most the "
                      "scene's off-screen framebuffer)", kind="int", ge=16, le=7680)
    height: int = _opt(720, "px", "video height (even)", kind="int", ge=16, le=4320)
    fps: float = _opt(30.0, "1/s", "frames per second (1 s simulated = 1 s of video; at most "
                      "the control rate, the rate of the log)", gt=0)
    camera: str = _opt("composite", "-", "composite: chase view with a top-down inset map of "
                       "the formation against its target polygon; chase: follows the "
                       "formation with lag; tracking: follows it without lag; overview: "
                       "fixed, fitted to the whole flight; top: fixed, straight down",
                       kind="str", choices=CAMERAS)
    shadows: bool = _opt(False, "-", "draw shadows (a shadow-map pass per frame, ~3x slower "
                         "on CPU rendering; drop_lines give the altitude cue without it)",
                         kind="bool")
    drop_lines: bool = _opt(True, "-", "a line from each drone to the floor and a ground "
                            "marker under it (reads altitude)", kind="bool")
    trails: bool = _opt(True, "-", "draw each drone's path", kind="bool")
    trail_seconds: float = _opt(8.0, "s", "keep the last this many seconds of each trail "
                                "(0: the whole flight)", ge=0)
    trail_fade: bool = _opt(True, "-", "trails fade with age (oldest point at "
                            "TRAIL_MIN_ALPHA opacity)", kind="bool")
    trail_stride: int = _opt(3, "-", "use every k-th frame as a trail point (0.1 s at 30 "
                             "fps; further thinned to stay within the segment budget)",
                             kind="int", gt=0)
    links: bool = _opt(True, "-", "draw leader-follower links", kind="bool")
    path_ahead: float = _opt(10.0, "s", "draw the leader's reference path this many seconds "
                             "ahead, and its waypoints, faintly (0: off)", ge=0)
    target_circle: bool = _opt(True, "-", "draw the target circle of radius R around the "
                               "leader", kind="bool")
    hud: bool = _opt(True, "-", "draw the HUD: scenario, time, leader speed and altitude, "
                     "formation errors, status, wind when logged", kind="bool")
    legend: bool = _opt(True, "-", "draw the legend of drone colours and names", kind="bool")
    inset_size: float = _opt(0.42, "-", "composite camera: side of the square inset map as a "
                             "fraction of the video height", gt=0, le=1.0)
    chase_lag: float = _opt(1.2, "s", "chase and composite cameras: time constant of the "
                            "camera's lag behind the formation (0: no lag)", ge=0, le=60.0)
    crf: int = _opt(23, "-", "x264 constant rate factor: 0 lossless, 23 x264's default, 51 "
                    "worst", kind="int", ge=0, le=51)
    antialias_samples: int = _opt(0, "-", "multisample anti-aliasing samples (0 = off; 4 "
                                  "halves the frame rate on CPU rendering)", kind="int", ge=0,
                                  le=16)
    preset: str = _opt("veryfast", "-", "x264 speed preset (veryfast encodes 1280x720 ~1.8x "
                       "faster than x264's medium at a similar size for these scenes)",
                       kind="str", choices=X264_PRESETS)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_option(f.name, getattr(self, f.name), f.metadata)
        for name in ("width", "height"):
            value = getattr(self, name)
            if value % 2:
                raise ParameterError(f"video {name} = {value}: must be even for H.264 with "
                                     f"yuv420p; use {value - 1} or {value + 1}")
