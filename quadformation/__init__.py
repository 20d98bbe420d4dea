"""quadformation: leader-follower quadrotor formations under T-S fuzzy PDC/LQR control on MuJoCo.

Implements Saif et al., "Multi-Model Fuzzy Formation Control of UAV Quadrotors". See
README.md and docs/model.md.

The public API is importable from the package itself; each name is loaded on first use
(PEP 562), so ``import quadformation`` stays light and imports neither MuJoCo nor numba::

    import quadformation as qf

    res = qf.simulate(qf.load_scenario("x"))
    qf.compute_metrics(res).formation_radius_error_m
    qf.write_figures(res, "out", fmt="svg")      # trajectories.svg, distances.svg, ...
    qf.render_result(res, "out/x.mp4")           # the video (off-screen OpenGL)
"""

import importlib as _importlib
import os as _os
from importlib import metadata as _metadata

# MuJoCo picks its OpenGL backend when it is first imported. This is the one place the
# project chooses it: EGL renders off-screen with no display (GPU or Mesa's llvmpipe).
# A user's own MUJOCO_GL wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

try:  # the one source of the version is pyproject.toml, read from the installed metadata
    __version__ = _metadata.version("quadformation")
except _metadata.PackageNotFoundError:  # a source tree on sys.path, never installed
    __version__ = "0+unknown"

#: Public name -> the module that defines it.
_API = {
    "load_scenario": "quadformation.scenario",
    "Scenario": "quadformation.scenario",
    "simulate": "quadformation.sim",
    "SimResult": "quadformation.results",
    "Controller": "quadformation.laws.base",
    "CompiledLaw": "quadformation.laws.base",
    "HostLaw": "quadformation.laws.host",
    "Law": "quadformation.config.registry",
    "register_law": "quadformation.config.registry",
    "Formation": "quadformation.config.strategies",
    "register_formation": "quadformation.config.strategies",
    "CompiledFormation": "quadformation.formations.base",
    "compute_metrics": "quadformation.metrics",
    "Metrics": "quadformation.metrics",
    "QuadrotorParams": "quadformation.config.vehicle",
    # figures of a run (matplotlib Figures, no pyplot) and of a sweep's results table
    "run_figures": "quadformation.plots",
    "write_figures": "quadformation.plots",
    "save_figure": "quadformation.plots",
    "trajectories_figure": "quadformation.plots",
    "distances_figure": "quadformation.plots",
    "inputs_figure": "quadformation.plots",
    "disturbances_figure": "quadformation.plots",
    "FIGURE_FORMATS": "quadformation.plots",
    "sweep_figures": "quadformation.sweeps.plots",
    "write_sweep_figures": "quadformation.sweeps.plots",
    # video
    "render_result": "quadformation.rendering",
    "render_saved_run": "quadformation.rendering",
    "render_video": "quadformation.rendering",
    "iter_frames": "quadformation.rendering",
    "load_saved_run": "quadformation.rendering",
    "VideoOptions": "quadformation.rendering",
    "Annotation": "quadformation.rendering",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    """Import a public name's module on first access (PEP 562)."""
    try:
        module = _API[name]
    except KeyError:
        raise AttributeError(f"module 'quadformation' has no attribute {name!r}") from None
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip this hook
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
