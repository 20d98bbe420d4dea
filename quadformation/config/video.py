"""How a run is rendered: the ``[video]`` section (:class:`VideoOptions`).

The renderer (:mod:`quadformation.render`) reads these options; they are declared here,
in the configuration layer, like every other scenario section.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadformation.config.fields import FieldError, Section, key

#: Camera set-ups (``VideoOptions.camera``).
CAMERAS = ("composite", "chase", "tracking", "overview", "top")
#: x264 presets, fastest first (``VideoOptions.preset``).
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow",
                "slower", "veryslow")


@dataclass(frozen=True)
class VideoOptions(Section):
    """How a run is rendered: the ``[video]`` section of a scenario, field for field.

    Every field carries its schema (unit, meaning, kind, accepted values, bounds) as
    metadata: the scenario loader checks ``[video]`` keys against it and
    ``scenarios/README.md`` documents them from it. Constructing one checks every value
    and raises :class:`~quadformation.errors.ParameterError` naming the field.
    """

    table = "video"

    width: int = key(1280, "px", "video width (even, for H.264 with yuv420p; at most the "
                      "scene's off-screen framebuffer)", kind="int", ge=16, le=7680)
    height: int = key(720, "px", "video height (even)", kind="int", ge=16, le=4320)
    fps: float = key(30.0, "1/s", "frames per second (1 s simulated = 1 s of video; at most "
                      "the control rate, the rate of the log)", gt=0)
    camera: str = key("composite", "-", "composite: chase view with a top-down inset map of "
                       "the formation against its target polygon; chase: follows the "
                       "formation with lag; tracking: follows it without lag; overview: "
                       "fixed, fitted to the whole flight; top: fixed, straight down",
                       kind="str", choices=CAMERAS)
    shadows: bool = key(False, "-", "draw shadows (a shadow-map pass per frame, ~3x slower "
                         "on CPU rendering; drop_lines give the altitude cue without it)",
                         kind="bool")
    drop_lines: bool = key(True, "-", "a line from each drone to the floor and a ground "
                            "marker under it (reads altitude)", kind="bool")
    trails: bool = key(True, "-", "draw each drone's path", kind="bool")
    trail_seconds: float = key(8.0, "s", "keep the last this many seconds of each trail "
                                "(0: the whole flight)", ge=0)
    trail_fade: bool = key(True, "-", "trails fade with age (oldest point at "
                            "TRAIL_MIN_ALPHA opacity)", kind="bool")
    trail_stride: int = key(3, "-", "use every k-th frame as a trail point (0.1 s at 30 "
                             "fps; further thinned to stay within the segment budget)",
                             kind="int", gt=0)
    links: bool = key(True, "-", "draw leader-follower links", kind="bool")
    path_ahead: float = key(10.0, "s", "draw the leader's reference path this many seconds "
                             "ahead, and its waypoints, faintly (0: off)", ge=0)
    target_circle: bool = key(True, "-", "draw the target circle of radius R around the "
                               "leader", kind="bool")
    hud: bool = key(True, "-", "draw the HUD: scenario, time, leader speed and altitude, "
                     "formation errors, status, wind when logged", kind="bool")
    legend: bool = key(True, "-", "draw the legend of drone colours and names", kind="bool")
    inset_size: float = key(0.42, "-", "composite camera: side of the square inset map as a "
                             "fraction of the video height", gt=0, le=1.0)
    chase_lag: float = key(1.2, "s", "chase and composite cameras: time constant of the "
                            "camera's lag behind the formation (0: no lag)", ge=0, le=60.0)
    crf: int = key(23, "-", "x264 constant rate factor: 0 lossless, 23 x264's default, 51 "
                    "worst", kind="int", ge=0, le=51)
    antialias_samples: int = key(0, "-", "multisample anti-aliasing samples (0 = off; 4 "
                                  "halves the frame rate on CPU rendering)", kind="int", ge=0,
                                  le=16)
    preset: str = key("veryfast", "-", "x264 speed preset (veryfast encodes 1280x720 ~1.8x "
                       "faster than x264's medium at a similar size for these scenes)",
                       kind="str", choices=X264_PRESETS)

    def check(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if value % 2:
                raise FieldError(f"[video] {name} = {value}: must be even for H.264 with "
                                 f"yuv420p; use {value - 1} or {value + 1}", keys=(name,))
