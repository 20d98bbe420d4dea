"""The off-screen OpenGL side: the render copy of the model, the framebuffer a frame is drawn
into and read back from, and what to do when OpenGL cannot start."""

from __future__ import annotations

import importlib
import os
import threading
import weakref

import mujoco
import numpy as np

from quadformation.errors import RenderError
from quadformation.config.video import VideoOptions

#: Grid cells per side of a finite ground plane on the render copy (see module docstring);
#: planes already coarser keep their spacing.
PLANE_RENDER_CELLS = 8
#: Largest shadow map, px, when shadows are on (MuJoCo's default 4096 costs ~1.5x more on
#: llvmpipe and the drones' shadows read the same at 2048).
SHADOW_MAP_SIZE = 2048
#: MuJoCo font scale (mjtFontScale, %) for a 720 px high picture; scaled with the height
#: to the nearest of MuJoCo's steps (50 ... 300).
FONT_SCALE_720 = 150


def _gl_backend() -> str | None:
    """The OpenGL backend MuJoCo chose when it was imported (egl, osmesa, glfw, ...)."""
    try:
        module = importlib.import_module("mujoco.gl_context").GLContext.__module__
    except Exception:  # no backend at all: the error text below says what failed
        return None
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "mujoco" else None


def _gl_error(err: BaseException) -> RenderError:
    env = os.environ.get("MUJOCO_GL")
    backend = _gl_backend() or env or "<unset>"
    late = ""
    if env and backend != env.lower().strip():
        late = (f" (MUJOCO_GL is now {env!r}, but MuJoCo was imported before it was set and "
                f"uses {backend!r}: import quadformation before mujoco, or export MUJOCO_GL)")
    return RenderError(
        f"MuJoCo could not start off-screen OpenGL via MUJOCO_GL={backend}{late}; install "
        "Mesa's EGL with `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (or set "
        "MUJOCO_GL=osmesa, which needs `apt-get install libosmesa6`), or run without video "
        f"using `--no-video`. Original error: {type(err).__name__}: {err}")



def font_scale(height: int) -> int:
    """MuJoCo font scale (%) for a picture ``height`` px high: FONT_SCALE_720 at 720 px,
    rounded to MuJoCo's steps of 50 within 50..300."""
    return int(min(300, max(50, 50 * round(FONT_SCALE_720 * height / 720 / 50))))


#: Per thread, ``.gl``: the GL context this module made current last in it (a weak
#: reference), to give back after a canvas is released (freeing a canvas makes its own
#: context current first; a context is current in one thread at a time).
_current = threading.local()
#: Canvases garbage-collected in a thread that does not own their context: released by the
#: owner's next :meth:`_Canvas.make_current` (a context can be current in one thread only).
_pending: list[tuple[int, object, object]] = []


def _make_current(gl) -> None:
    gl.make_current()
    _current.gl = weakref.ref(gl)


def _release(owner: int, gl, con) -> None:
    """Free a canvas's MuJoCo render context inside its own GL context, then that context,
    then make current again the context that was current before.

    ``mjr_freeContext`` deletes its textures, font lists and framebuffers by name in
    whatever context is current, and names are per context (every canvas's framebuffer is
    1): a canvas freed -- or garbage-collected -- while another one is current would delete
    that one's framebuffer and fonts, so that its frames come out wrong (HUD and picture
    missing) with no error. This is also a canvas's finalizer, run when one is collected
    without :meth:`_Canvas.close` (an environment nobody closed)."""
    if threading.get_ident() != owner:
        _pending.append((owner, gl, con))  # its owner frees it at its next make_current
        return
    ref = getattr(_current, "gl", None)
    previous = ref() if ref is not None else None
    if con is not None:
        gl.make_current()
        con.free()
    gl.free()
    if previous is not None and previous is not gl:
        _make_current(previous)
    else:  # nothing of ours was current, or this one: none is now
        _current.gl = None


def _release_pending() -> None:
    """Release the canvases collected in other threads that belong to this one."""
    me = threading.get_ident()
    mine = [item for item in _pending if item[0] == me]
    for item in mine:
        _pending.remove(item)
        _release(*item)


class _Canvas:
    """An off-screen OpenGL context and MuJoCo render context of one picture size: main
    view, inset map and overlays drawn into one framebuffer, read back as RGB. Released by
    :meth:`close`, or safely by the garbage collector (:func:`_release`)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int):
        self.gl = None
        self.con = None
        self._finalizer = None
        try:
            self.gl = mujoco.GLContext(width, height)
            _make_current(self.gl)
            self.con = mujoco.MjrContext(model, font_scale(height))
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        except Exception as err:  # any failure here is the GL stack; sizes are checked before
            self.close()
            raise _gl_error(err) from err
        self._finalizer = weakref.finalize(self, _release, threading.get_ident(), self.gl,
                                           self.con)
        self._finalizer.atexit = False  # at exit the process's contexts go with it
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.buffer = np.empty((height, width, 3), dtype=np.uint8)

    def make_current(self) -> None:
        """Make this canvas's OpenGL context the thread's current one (several canvases may
        be open in one thread: a video and an environment's frames)."""
        if _pending:
            _release_pending()
        _make_current(self.gl)

    def read(self) -> np.ndarray:
        mujoco.mjr_readPixels(self.buffer, None, self.rect, self.con)
        return np.flipud(self.buffer).copy()

    def close(self) -> None:
        if self._finalizer is not None:
            self._finalizer()  # once: frees con in its own context, then gl
        elif self.gl is not None:  # a canvas that failed to start: what it made, alike
            _release(threading.get_ident(), self.gl, self.con)
        self._finalizer, self.con, self.gl = None, None, None


def check_gl() -> None:
    """Raise :class:`RenderError` if an off-screen OpenGL context cannot be made.

    Cheap (a 16x16 framebuffer of an empty model); call it before a long run that ends in
    a video so a missing EGL fails in seconds, not after the simulation.
    """
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><visual><global offwidth="16" offheight="16"/>'
        '<quality offsamples="0" shadowsize="0"/></visual></mujoco>')
    data = mujoco.MjData(model)
    canvas = _Canvas(model, 16, 16)
    try:
        scn = mujoco.MjvScene(model, maxgeom=10)
        mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(),
                               mujoco.mjtCatBit.mjCAT_ALL, scn)
        mujoco.mjr_render(canvas.rect, scn, canvas.con)
        canvas.read()
    except Exception as err:
        raise _gl_error(err) from err
    finally:
        canvas.close()



def render_model(model: mujoco.MjModel, options: VideoOptions) -> mujoco.MjModel:
    """A copy of ``model`` with the render-only settings of ``options`` applied.

    Multisampling (``vis.quality.offsamples``), shadow casting of every light and the shadow
    map size, and a coarse rendering grid on finite planes (module docstring). The physics
    of the copy are untouched; the original model is not modified.
    """
    m = model.__copy__()
    m.vis.quality.offsamples = options.antialias_samples
    if options.shadows:
        m.light_castshadow[:] = 1
        m.vis.quality.shadowsize = min(int(m.vis.quality.shadowsize), SHADOW_MAP_SIZE)
    planes = np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    for g in planes:
        half = float(max(m.geom_size[g, 0], m.geom_size[g, 1]))
        if half > 0:  # a zero half-size is an infinite plane, drawn without the grid
            m.geom_size[g, 2] = max(float(m.geom_size[g, 2]), 2 * half / PLANE_RENDER_CELLS)
    return m
