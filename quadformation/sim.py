"""The thin shell that wires plant, controller and formation; returns a named result.

Per control update (``control_rate`` Hz) one call of :func:`quadformation.loop.control_step`
(state, checks, measurement, references, the control law, mixer, motors, forces, for every
drone), then ``substeps`` MuJoCo steps. The log is time-major and preallocated; a run that
diverges or is interrupted keeps everything computed up to that point.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from quadformation import disturbances, logstore, mjc
from quadformation import loop as loop_kernel
from quadformation.errors import ParameterError, ScenarioError
from quadformation.formations import host as host_formation
from quadformation.formations.build import build_formation
from quadformation.forces import plant_constants
from quadformation.frames import NX
from quadformation.jit import uncompiled
from quadformation.laws import host
from quadformation.laws.base import CompiledLaw, Controller
from quadformation.mixer import Mixer
from quadformation.plant import MujocoPlant
from quadformation.references import leader_reference_table
from quadformation.results import STREAMED_INPUTS, SimResult
from quadformation.scenario import Scenario
from quadformation.scene import Scene, build_scene

__all__ = ["Loop", "SimResult", "simulate", "resolve_actuation"]

#: With "auto" actuation, scenes of more drones than this use the wrench path: MuJoCo's
#: site-actuator transmissions cost ~ actuators x DOF (docs/performance.md).
AUTO_ROTOR_LIMIT = 16


def resolve_actuation(sc: Scenario) -> str:
    if sc.sim.actuation != "auto":
        return sc.sim.actuation
    return "rotors" if 1 + sc.n_followers <= AUTO_ROTOR_LIMIT else "wrench"


@dataclass
class Loop:
    """Everything a run needs, built once from a scenario (gains designed ahead of the loop)."""

    scenario: Scenario
    scene: Scene
    plant: MujocoPlant
    controller: Controller
    mixer: Mixer
    #: the formation strategy (``formation.mode``), built by its registered builder: a
    #: CompiledFormation, or a plain-Python strategy (:mod:`quadformation.formations.host`)
    formation: object
    #: the registered law the controller was built from (``control.law``); "" for a law
    #: given as ``law=``, which its own ``name`` names
    law_name: str = ""

    @classmethod
    def build(cls, sc: Scenario, *, law=None) -> "Loop":
        """Build the loop; a parameter set that MuJoCo, the LQR design or the pre-flight
        stability check rejects raises ScenarioError naming the scenario.

        ``law`` replaces the scenario's ``control.law``: a controller (``law()`` returning
        a :class:`~quadformation.laws.base.CompiledLaw`), or a plain-Python law
        (:mod:`quadformation.laws.host`: an object with ``update`` or a function)."""
        try:
            return cls._build(sc, law)
        except ParameterError as exc:
            raise ScenarioError(f"{sc.source}: {exc}") from None
        except ValueError as exc:  # MuJoCo's compiler on extreme parameters
            raise ScenarioError(f"{sc.source}: the scene could not be built from these "
                                f"parameters ({exc}); check [quadrotor]") from None

    @classmethod
    def _build(cls, sc: Scenario, law=None) -> "Loop":
        if resolve_actuation(sc) == "wrench" and sc.sim.integrator == "rk4":
            raise ParameterError(
                f"[sim] actuation = {sc.sim.actuation!r} (the wrench path) with integrator = "
                "'rk4': the rotor force goes through qfrc_applied in the world frame and is "
                "held over the whole physics step, so RK4's stages do not see it turn with the "
                "body and the path is first order (0.81 mm and 8 urad from an exact rigid body "
                "over 1 s). Use integrator = 'euler' or 'implicitfast', or actuation = "
                "'rotors' (site motors, which RK4 integrates to 1e-13 m)")
        p = sc.quadrotor  # the controller's model
        flown = disturbances.plant_params(p, sc.plant)  # the drone MuJoCo flies
        scene = build_scene(flown, sc.initial_positions,
                            initial_yaw=np.full(1 + sc.n_followers, np.deg2rad(sc.leader.yaw_deg)),
                            timestep=sc.sim.timestep, integrator=sc.sim.integrator,
                            damping=sc.sim.damping,
                            trans_friction=sc.aero.trans_friction,
                            render_size=(sc.video.width, sc.video.height),
                            actuation=resolve_actuation(sc), contacts=sc.sim.contacts == "on")
        aero = sc.aero
        plant = MujocoPlant(scene, aero=aero, aero_update=sc.sim.aero_update,
                            constants=plant_constants(flown, aero=aero,
                                                      controller_thrust_coeff=p.thrust_coeff))
        if law is None:
            controller = build_controller(sc)
        else:
            controller = host.as_controller(law)
        return cls(sc, scene, plant, controller, Mixer(p), build_formation(sc),
                   law_name=sc.control.law if law is None else "")

    @property
    def followers(self):
        """The strategy over the complete graph for NumPy callers
        (:class:`~quadformation.formations.base.FollowerReferences`)."""
        from quadformation.formations.references import FollowerReferences

        return FollowerReferences(self.formation, self.scenario.n_followers)


def build_controller(sc: Scenario) -> Controller:
    """The scenario's control law (``control.law``), gains designed ahead of the loop, by
    the law's own builder from the registry (:mod:`quadformation.laws`).

    Raises
    ------
    ParameterError
        what the design refuses; a plug-in law that raises anything else is reported with
        its name and package.
    """
    law = sc.law
    try:
        built = law.build(sc)
    except ParameterError:
        raise
    except Exception as exc:  # noqa: BLE001 - a plug-in's bug, reported as such
        raise ParameterError(f"control.law = {law.name!r} (from {law.package}): designing its "
                             f"gains raised {type(exc).__name__}: {exc}") from exc
    try:  # a compiled controller, or a plain-Python law, as simulate(law=) takes them
        return host.as_controller(built, name=law.name)
    except TypeError as exc:
        raise ParameterError(f"control.law = {law.name!r} (from {law.package}): its build() "
                             f"returned {type(built).__name__}: {exc}") from None


_WHY = {loop_kernel.NONFINITE: "has a non-finite state",
        loop_kernel.TILTED: "tilted beyond sim.max_tilt_deg",
        loop_kernel.RUNAWAY: "went beyond sim.max_distance",
        loop_kernel.BADCOMMAND: "got a non-finite command from its control law",
        loop_kernel.GROUNDED: "fell below sim.min_altitude (hit the ground)"}

#: MuJoCo's warnings that mean its state can no longer be trusted (it may have reset it).
FATAL_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")


def mujoco_warnings(data: mujoco.MjData) -> list[str]:
    """Names and counts of the fatal MuJoCo warnings raised so far (MuJoCo's own counters)."""
    out = []
    for name in FATAL_WARNINGS:
        stat = data.warning[int(getattr(mujoco.mjtWarning, name))]
        if stat.number > 0:
            out.append(f"{name} x{stat.number} (info {stat.lastinfo})")
    return out


#: What to look at, by the check that stopped a flight (the rest: an unstable flight).
_ADVICE = {loop_kernel.BADCOMMAND: "Check the control law's commands.",
           loop_kernel.GROUNDED: "Check the thrust the control law commands (sim.min_altitude "
                                 "= -1 lets drones rest on the floor instead)."}


def _divergence_message(names, drone: int, t: float, why: str, code: int = -1) -> str:
    who = f"drone {drone} ({names[drone]}) " if drone >= 0 else ""
    advice = _ADVICE.get(code, "Lower the formation gains, slow the leader, or check the "
                               "parameters.")
    return f"{who}{why} at t = {t:.3f} s; the log up to there is kept. {advice}"


def allocate_log(T: int, n: int, law_log_size: int, *, measured: bool,
                 directory: Path | None = None, worlds: int | None = None,
                 buffers: logstore.LogBuffers | None = None,
                 unkept: frozenset[str] = frozenset()) -> loop_kernel.LogArrays:
    """The preallocated time-major log of a run, in memory or streamed into ``directory``
    (:mod:`quadformation.logstore`), or of ``worlds`` runs along a leading axis; without
    ``measured`` the measured-state array is the true-state array itself; ``unkept``
    arrays hold one row per world (:func:`quadformation.logstore.allocate`)."""
    return loop_kernel.LogArrays(**logstore.allocate(T, n, law_log_size, measured=measured,
                                                     directory=directory, worlds=worlds,
                                                     buffers=buffers, unkept=unkept))


@dataclass(frozen=True)
class HostLawInfo:
    """What a result records of a plain-Python law (a :class:`CompiledLaw`'s names)."""

    name: str
    log_name: str
    log_size: int


@dataclass
class _Run:
    """The loop's state for one flight (built by :func:`prepare_run`)."""

    loop: Loop
    law: CompiledLaw | HostLawInfo
    fly: object  # loop.fly_chunk (loop.host_advance for a host law), or its un-compiled self
    update: object  # the law's kernel, or its un-compiled self (None for a host law)
    formation: object  # the formation strategy's kernel, or its un-compiled self
    formation_params: object  # its constants
    law_state: np.ndarray
    consts: loop_kernel.LoopConstants
    tables: loop_kernel.Tables
    log: loop_kernel.LogArrays
    seen: np.ndarray
    log_dir: Path | None = None
    host: object = None  # a plain-Python law, called once per update
    t: np.ndarray | None = None  # (T,) s, control times (host laws are given t)
    problem: str = ""  # why a host law's command could not be flown
    sensed: int = -1  # the last row a host flight has sensed (steps 1-4)
    sense: object = None  # loop.sense_step, or its un-compiled self (host laws)
    strategy: object = None  # a plain-Python formation strategy, called once per update

    def chunk(self, k0: int, k1: int, k_last: int) -> tuple[int, int, int]:
        """Fly control updates k0 .. k1 - 1 (see :func:`loop.fly_chunk`), MuJoCo's stage
        timers off (:data:`quadformation.mjc.untimed`)."""
        with mjc.untimed:
            return self._chunk(k0, k1, k_last)

    def _chunk(self, k0: int, k1: int, k_last: int) -> tuple[int, int, int]:
        pl = self.loop.plant
        model, data = mjc.addresses(pl.model, pl.data)
        if self.host is not None or self.strategy is not None:
            return self._host_chunk(k0, k1, k_last, model, data)
        try:
            return self.fly(k0, k1, k_last, model, data, self.loop.scenario.substeps,
                            pl.per_step_forces, pl.aero_update == "physics",
                            pl.actuation == "wrench", pl.qpos, pl.qvel, self.update,
                            self.law.params, self.law_state, self.formation,
                            self.formation_params, self.consts, self.tables, self.log,
                            self.seen, pl.ctrl, pl.aero_buffer, pl.qfrc)
        except Exception as exc:  # noqa: BLE001 - a law's kernel raised (sim.engine = "reference")
            if (type(exc).__module__.startswith("numba")
                    and self.loop.scenario.sim.engine == "fast"):
                raise  # a kernel numba cannot compile: prepare_run reports it for its law
            # the flight ends at the update it raised in (its physics had not run): the rows
            # before it are kept, as for a non-finite command
            self.problem = f"a control update of law {self.law.name!r} raised {host.raised(exc)}"
            rate = self.loop.scenario.sim.control_rate
            return min(int(math.floor(pl.time * rate + 1e-6)), k_last), loop_kernel.BADCOMMAND, -1

    def _host_chunk(self, k0: int, k1: int, k_last: int, model, data
                    ) -> tuple[int, int, int]:
        """The host path: per update, the law (or the formation strategy, or both) in
        Python between two compiled calls' worth of the same kernels the compiled loop runs
        (sensing; the compiled law, actuation, physics and the next update's sensing)."""
        pl, c, tab, log = self.loop.plant, self.consts, self.tables, self.log
        if self.sensed != k0:
            status, drone = self.sense_row(k0)
            if status != loop_kernel.OK:
                return k0, status, drone
        measured = log.measured if c.sensors_on else log.state
        n, size, name = pl.qpos.shape[0], self.law.log_size, self.law.name
        for k in range(k0, k1):
            if self.host is None:  # a compiled law around a plain-Python strategy
                status, drone = self.fly(
                    k, k_last, model, data, self.loop.scenario.substeps, pl.per_step_forces,
                    pl.aero_update == "physics", pl.actuation == "wrench", pl.qpos, pl.qvel,
                    self.update, self.law.params, self.law_state, self.formation,
                    self.formation_params, c, tab, log, self.seen, pl.ctrl, pl.aero_buffer,
                    pl.qfrc)
                if status == loop_kernel.OK and k != k_last:
                    status, drone = self._references(k + 1)
                if k == k_last and status == loop_kernel.OK:
                    return k + 1, loop_kernel.OK, -1
                self.sensed = k + 1
                if status != loop_kernel.OK:
                    return (k if status == loop_kernel.BADCOMMAND and drone >= 0 else k + 1,
                            status, drone)
                continue
            x, ref = measured[k].view(), log.ref[k].view()
            x.flags.writeable = ref.flags.writeable = False
            try:
                out = self.host.update(float(self.t[k]), x, ref, float(tab.thrust_ff[k]))
            except Exception as exc:  # noqa: BLE001 - the user's law raised: the flight ends
                self.problem = f"control law {name!r} raised {host.raised(exc)} at update {k}"
                return k, loop_kernel.BADCOMMAND, -1
            try:
                u, extra = host.checked_command(out, n, size, name, k)
            except host.BadCommand as exc:
                self.problem = str(exc)
                return k, loop_kernel.BADCOMMAND, exc.drone
            log.u[k] = u
            if size:
                log.law_log[k] = extra
            status, drone = self.fly(k, k_last, model, data, self.loop.scenario.substeps,
                                     pl.per_step_forces, pl.aero_update == "physics",
                                     pl.actuation == "wrench", pl.qpos, pl.qvel, self.formation,
                                     self.formation_params, c, tab, log, self.seen, pl.ctrl,
                                     pl.aero_buffer, pl.qfrc)
            if k == k_last:
                return k + 1, loop_kernel.OK, -1
            if status == loop_kernel.OK:
                status, drone = self._references(k + 1)
            self.sensed = k + 1
            if status != loop_kernel.OK:
                return k + 1, status, drone
        return k1, loop_kernel.OK, -1

    def _references(self, k: int) -> tuple[int, int]:
        """Row k's followers' references from a plain-Python strategy (after row k's
        sensing); (OK, -1), or BADCOMMAND when they cannot be flown (``problem`` says why)."""
        if self.strategy is None:
            return loop_kernel.OK, -1
        try:
            host_formation.references(self.strategy, k, float(self.t[k]), self.consts,
                                      self.tables, self.log)
        except Exception as exc:  # noqa: BLE001 - the user's strategy raised: the flight ends
            self.problem = (str(exc) if isinstance(exc, host_formation.BadReference) else
                            f"formation strategy {getattr(self.strategy, 'name', 'host')!r} "
                            f"raised {host.raised(exc)} at update {k}")
            return loop_kernel.BADCOMMAND, -1
        return loop_kernel.OK, -1

    def sense_row(self, k: int) -> tuple[int, int]:
        """Steps 1-4 of update k alone on the host path (state, checks, measurements,
        references of row k) ahead of its law's call, as :meth:`chunk` would begin it;
        (status, drone). For a caller that needs row k before choosing the commands (the
        environments of :mod:`quadformation.envs`)."""
        pl = self.loop.plant
        status, drone = self.sense(k, pl.qpos, pl.qvel, self.formation,
                                   self.formation_params, self.consts, self.tables,
                                   self.log, self.seen)
        if status == loop_kernel.OK:
            status, drone = self._references(k)
        self.sensed = k
        return status, drone

    def call(self, k: int) -> tuple[int, int]:
        """Control update k alone, no physics step (row k of the log)."""
        _, status, drone = self.chunk(k, k + 1, k)
        return status, drone

    def mark(self, rows: int, status: str = "flying", message: str = "") -> None:
        """Progress mark of a streamed log (no-op in memory)."""
        if self.log_dir is not None:
            sc = self.loop.scenario
            logstore.mark(self.log_dir, rows=rows, dt=1.0 / sc.sim.control_rate,
                          status=status, message=message,
                          meta={"law": self.law.name, "law_log_name": self.law.log_name,
                                "drone_names": list(self.loop.scene.names),
                                "measured": self.consts.sensors_on})


def _fly(run: _Run, *, n_steps: int, dt: float, bar) -> tuple[int, int, int, str]:
    """The loop, in chunks of :data:`logstore.MARK_EVERY` control updates (each one compiled
    call); between chunks: progress, the log's mark, MuJoCo's warnings and resets.
    Returns (rows kept, status, drone, MuJoCo problem or "")."""
    data = run.loop.plant.data
    k = 0
    while k <= n_steps:
        k1 = min(k + logstore.MARK_EVERY, n_steps + 1)
        k_new, status, drone = run.chunk(k, k1, n_steps)
        # MuJoCo resets an unstable simulation (time back to 0) and warns: find the update
        # whose physics it happened in; the rows after it are not this flight's.
        stepped = min(k_new, n_steps)  # updates whose physics steps ran
        if data.time < stepped * dt - 1e-9 * (stepped + 1):
            reset_row = stepped - 1 - int(math.floor(data.time / dt + 1e-9))
            return reset_row + 1, -1, -1, "MuJoCo reset the simulation: " + (
                ", ".join(mujoco_warnings(data)) or "unstable")
        problems = mujoco_warnings(data)
        if problems:
            return k_new, -1, -1, "MuJoCo warned: " + ", ".join(problems)
        if status != loop_kernel.OK:
            return k_new, status, drone, run.problem
        bar.update(min(k_new, n_steps) - min(k, n_steps))
        run.mark(k_new)
        k = k_new
    return n_steps + 1, loop_kernel.OK, -1, ""


def simulate(sc: Scenario, *, duration: float | None = None, progress: bool = False,
             loop: Loop | None = None, log_dir: str | Path | None = None,
             law=None) -> SimResult:
    """Fly a scenario on MuJoCo.

    Parameters
    ----------
    sc : Scenario.
    law : fly this law instead of the scenario's ``control.law``: a controller object
        (``law()`` returning a :class:`~quadformation.laws.base.CompiledLaw`), a
        plain-Python law (an object with ``update(t, x, ref, thrust_ff)``, or such a
        function: :mod:`quadformation.laws.host`). Not with ``loop``.
    duration : s, overrides ``sc.sim.duration`` (and shortens ``final_window`` to fit); the
        result's scenario records it.
    progress : show a progress bar on stderr (off by default: a script or notebook asks
        for it; ``quadformation run`` shows it in a terminal). The bar stays when the flight
        ends, showing how far it flew.
    loop : a prebuilt :class:`Loop` (e.g. to reuse its scene for rendering).
    log_dir : stream the log into this folder as it is flown (memory-mapped ``.npy`` files
        and a progress mark, :mod:`quadformation.logstore`): the flight is bounded by disk
        instead of RAM and a killed process keeps every row up to the last mark
        (:meth:`SimResult.load` reads it). The result's arrays are then views of those files.
    """
    if duration is not None:
        # recorded in the result's scenario, so its resolved form re-runs this flight
        sim = dataclasses.replace(sc.sim, duration=float(duration),
                                  final_window=min(sc.sim.final_window, float(duration)))
        sc = sc.replace(sim=sim)
    if loop is not None and law is not None:
        raise ValueError("simulate(): give law= or loop=, not both (a loop has its law)")
    loop = loop or Loop.build(sc, law=law)
    run, t = prepare_run(sc, loop, log_dir=None if log_dir is None else Path(log_dir))
    n_steps = len(t) - 1
    dt_c = 1.0 / sc.sim.control_rate
    # leave=True: a fast flight's bar would otherwise vanish before it was ever drawn full
    bar = tqdm(total=n_steps, desc=f"{sc.name}: flying", unit="step", disable=not progress,
               leave=True, mininterval=0.5)
    wall0 = time.perf_counter()
    try:
        keep, code, drone, problem = _fly(run, n_steps=n_steps, dt=dt_c, bar=bar)
        keep, status, message = outcome(loop.scene.names, t, keep, code, drone, problem)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (quadformation.signals.Terminated)
        # the row being written may be partial: keep the ones before it
        done = int(np.searchsorted(t, loop.plant.time - 1e-9))
        keep = max(done, 1)
        status, message = "interrupted", (f"{str(exc) or 'interrupted by the user'} at "
                                          f"t = {loop.plant.time:.3f} s")
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    run.mark(keep, status, message)
    return result_of(sc, t, run, keep=keep, status=status, message=message, wall=wall,
                     names=loop.scene.names)


def outcome(names, t: np.ndarray, keep: int, code: int, drone: int, problem: str
            ) -> tuple[int, str, str]:
    """(rows kept, status, message) of a flight that stopped at row ``keep`` with status
    ``code`` (and MuJoCo's ``problem``, if any)."""
    if code == loop_kernel.OK:
        return keep, "completed", ""
    why = problem or _WHY[code]
    return max(keep, 1), "diverged", _divergence_message(names, drone, t[min(keep, len(t) - 1)],
                                                         why, code)


def result_of(sc: Scenario, t: np.ndarray, run, *, keep: int, status: str, message: str,
              wall: float, names: tuple[str, ...],
              unkept: frozenset[str] = frozenset()) -> SimResult:
    """The SimResult of a flown log: ``run`` holds ``log``, ``law``, ``tables`` and
    ``consts`` (a single flight's :class:`_Run` or a batched world). The ``unkept`` log
    arrays (a batch's, :func:`quadformation.batch.unkept_arrays`) come back with no rows,
    never as stale values; without ``ref`` the result carries the leader's reference table
    (:attr:`SimResult.leader_ref`), the same values the leader's ``ref`` would hold."""
    arrays = run.log._asdict()
    for name in unkept:
        arrays[name] = arrays[name][:0]
    return SimResult.from_log_arrays(
        sc, t, arrays, rows=keep, measured=run.consts.sensors_on,
        wind=run.tables.wind if sc.wind.active else None,
        leader_ref=run.tables.leader_ref if "ref" in unkept else None, status=status,
        message=message, wall_time_s=wall, drone_names=names, law=run.law.name,
        law_log_name=run.law.log_name)


def prepare_run(sc: Scenario, loop: Loop, *, log_dir: Path | None = None
                ) -> tuple[_Run, np.ndarray]:
    """Everything one flight needs ahead of the loop: tables, constants, the log (in memory
    or streamed into ``log_dir``), the law's states, compiled (numba's cache loaded) unless
    ``sim.engine = "reference"``. Returns the run and the control times t (T,)."""
    n = 1 + sc.n_followers
    plain = host.is_host_law(loop.controller)
    if plain:
        law = HostLawInfo(name=loop.law_name or host.law_name(loop.controller),
                          log_name=str(getattr(loop.controller, "log_name", "law")),
                          log_size=host.log_size_of(loop.controller))
    else:
        law = loop.controller.law()
    _check_log_room(sc, log_dir, law.log_size)
    if log_dir is not None:
        logstore.clear(log_dir, subfolders=(INPUTS,))
    strategy = loop.formation if host_formation.is_host_formation(loop.formation) else None
    formation = host_formation.PLACEHOLDER if strategy is not None else loop.formation
    t, tables, consts = flight_inputs(sc, mixer=loop.mixer.constants, formation=formation,
                                      plant=loop.plant.constants,
                                      directory=None if log_dir is None else log_dir / INPUTS)
    log = allocate_log(len(t), n, law.log_size, measured=consts.sensors_on,
                       directory=log_dir)
    if log_dir is not None:
        from quadformation.results import write_scenario

        log_dir.mkdir(parents=True, exist_ok=True)
        write_scenario(sc, log_dir / "scenario.toml", law=law.name)
        if sc.wind.active:
            logstore.save_table(log_dir, "wind", tables.wind)
    compiled = sc.sim.engine == "fast"

    def made(f):
        return f if compiled else uncompiled(f)

    pieces = dict(loop=loop, law=law, formation=made(formation.update),
                  formation_params=formation.params, consts=consts, tables=tables, log=log,
                  seen=np.zeros((n, NX)), log_dir=log_dir, t=t, strategy=strategy)
    if plain or strategy is not None:  # Python between the compiled kernels, per update
        run = _Run(**pieces, fly=made(loop_kernel.host_advance if plain else
                                      loop_kernel.law_advance),
                   update=None if plain else made(law.update),
                   law_state=np.zeros((n, 0)) if plain else law.new_state(n),
                   host=loop.controller if plain else None, sense=made(loop_kernel.sense_step))
        if compiled:  # compile both kernels on row 0 (no physics step, no Python call)
            pl = loop.plant
            model, data = mjc.addresses(pl.model, pl.data)
            fp = formation.params
            run.sense(0, pl.qpos, pl.qvel, run.formation, fp, consts, tables, log, run.seen)
            law_args = () if plain else (run.update, law.params, run.law_state)
            run.fly(0, 0, model, data, sc.substeps, pl.per_step_forces,
                    pl.aero_update == "physics", pl.actuation == "wrench", pl.qpos, pl.qvel,
                    *law_args, run.formation, fp, consts, tables, log, run.seen, pl.ctrl,
                    pl.aero_buffer, pl.qfrc)
            tables.formation_state[:] = formation.new_state(n)
            if not plain:
                run.law_state[:] = law.new_state(n)
        for obj in (loop.controller if plain else None, strategy):
            reset = getattr(obj, "reset", None)
            if callable(reset):
                reset(n, 1.0 / sc.sim.control_rate)
        return run, t
    run = _Run(**pieces, fly=made(loop_kernel.fly_chunk), update=made(law.update),
               law_state=law.new_state(n))
    if compiled:
        # Compile (or load numba's cache) outside the timed loop; row 0 and the law's
        # state are computed again from the start.
        try:
            run.call(0)
        except Exception as exc:  # noqa: BLE001 - numba's errors, reported for the law
            if not type(exc).__module__.startswith("numba"):
                raise
            first = str(exc).strip().splitlines()
            where = _law_origin(sc, law.name)
            raise ParameterError(
                f"control law {law.name!r}{where}: its kernel does not compile with numba "
                f"({' '.join(first[:3])[:400]} ...); run it with sim.engine = 'reference' to "
                "find the line in plain Python") from None
        run.law_state[:] = law.new_state(n)
        tables.formation_state[:] = formation.new_state(n)
    return run, t


def _law_origin(sc: Scenario, name: str) -> str:
    """" (from PACKAGE)" for a registered law of that name."""
    from quadformation.config.registry import laws

    law = laws().get(name)
    return f" (from {law.package})" if law is not None else ""


def _check_log_room(sc: Scenario, log_dir: Path | None, law_log_size: int) -> None:
    """The log must fit: in memory within the budget, streamed on the folder's disk."""
    from quadformation.scenario import LOG_BUDGET_BYTES, log_bytes

    size = log_bytes(sc, law_log_size)
    keys = "[sim] duration, control_rate and the formation's size"
    if log_dir is None:
        if size > LOG_BUDGET_BYTES:
            raise ParameterError(
                f"{keys}: the log of {sc.sim.duration:g} s for {1 + sc.n_followers} drones "
                f"would take {size / 2**30:.1f} GiB of memory (limit "
                f"{LOG_BUDGET_BYTES / 2**30:.0f} GiB); stream it to disk "
                "(simulate(..., log_dir=...); `quadformation run` always does) or shorten "
                "[sim] duration")
        return
    probe = Path(log_dir)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if size > 0.9 * free:
        raise ParameterError(
            f"{keys}: the log of {sc.sim.duration:g} s for {1 + sc.n_followers} drones would "
            f"take {size / 2**30:.1f} GiB and {probe} has {free / 2**30:.1f} GiB free; "
            "choose another output folder (--out) or shorten [sim] duration")


#: The last few leader tables, by what they are computed from: a sweep's samples mostly share
#: the leader's path, and the table costs more than a batched world's gains (bounded; each
#: caller gets its own copy).
_LEADER_TABLES: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _leader_table(sc: Scenario, t: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`leader_reference_table` of the scenario, computed once per distinct input."""
    key = (repr(sc.leader), len(t), dt, sc.quadrotor.gravity)
    hit = _LEADER_TABLES.get(key)
    if hit is None:  # per unit mass: m (1 z_ddot) is m z_ddot to the bit
        hit = leader_reference_table(
            sc.leader_path(), t, yaw=np.deg2rad(sc.leader.yaw_deg),
            gravity=sc.quadrotor.gravity, mass=1.0, feedforward=sc.leader.feedforward, dt=dt)
        if len(_LEADER_TABLES) >= 8:
            _LEADER_TABLES.pop(next(iter(_LEADER_TABLES)))
        _LEADER_TABLES[key] = hit
    return hit[0].copy(), sc.quadrotor.mass * hit[1]


#: Sub-folder of a streamed log that holds the time and the leader's table (not log arrays);
#: declared in :mod:`quadformation.results`, which reads the times back from it.
INPUTS = STREAMED_INPUTS
#: Control updates per piece of a streamed flight's time and leader table (about 30 MB of
#: temporaries; every entry depends on its own time only, so pieces give the same bits).
INPUT_CHUNK = 1 << 16


def _streamed_leader_table(sc: Scenario, T: int, dt: float, directory: Path
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The control times t (T,), the leader's reference (T, 12) and thrust feedforward (T,)
    of :func:`_leader_table`, computed piece by piece into memory-mapped files of
    ``directory``: a long flight holds them on disk, not in memory."""
    directory.mkdir(parents=True, exist_ok=True)

    def mapped(name: str, shape: tuple) -> np.ndarray:
        return np.lib.format.open_memmap(directory / f"{name}.npy", mode="w+", dtype=float,
                                         shape=shape).view(np.ndarray)

    t, refs, thrust_ff = (mapped("t", (T,)), mapped("leader_ref", (T, NX)),
                          mapped("thrust_ff", (T,)))
    path = sc.leader_path()
    for k0 in range(0, T, INPUT_CHUNK):
        k1 = min(k0 + INPUT_CHUNK, T)
        t[k0:k1] = np.arange(k0, k1) * dt
        refs[k0:k1], ff = leader_reference_table(
            path, t[k0:k1], yaw=np.deg2rad(sc.leader.yaw_deg), gravity=sc.quadrotor.gravity,
            mass=1.0, feedforward=sc.leader.feedforward, dt=dt)
        thrust_ff[k0:k1] = sc.quadrotor.mass * ff
    return t, refs, thrust_ff


def flight_inputs(sc: Scenario, *, mixer, formation, plant, directory: Path | None = None
                  ) -> tuple[np.ndarray, loop_kernel.Tables, loop_kernel.LoopConstants]:
    """What a flight reads at every update, computed ahead of it: the control times t (T,),
    the tables (the leader's reference and thrust feedforward; the disturbance tables drawn
    from the scenario seed's generators, one per feature; the graph's neighbour table and
    the formation strategy's fresh states) and the loop's constants, from the mixer's and
    plant's constants and the formation strategy (a
    :class:`~quadformation.formations.base.CompiledFormation`). A feature that is off gets
    no table and its switch off. With ``directory`` (a streamed flight longer than :data:`INPUT_CHUNK`
    updates) the time and the leader's table are files there, the same values."""
    from quadformation.formations.graph import graph_arrays, graph_params
    from quadformation.scenario import control_updates

    dt = 1.0 / sc.sim.control_rate
    T = control_updates(sc)  # the rows the log is sized for
    # thrust_ff goes to every drone: the followers track the leader's velocity, so they
    # share its vertical acceleration
    if directory is not None and T > INPUT_CHUNK:
        t, leader_refs, thrust_ff = _streamed_leader_table(sc, T, dt, directory)
    else:
        t = np.arange(T) * dt
        leader_refs, thrust_ff = _leader_table(sc, t, dt)
    n, T = 1 + sc.n_followers, len(t)
    rng = disturbances.feature_generators(sc.seed)
    sensors_on, links_on = sc.sensors.active, sc.links.active
    sensor_error = (disturbances.sensor_noise_table(sc.sensors, T, n, rng["sensors"])
                    if sensors_on else np.zeros((0, n, NX)))
    links = (disturbances.link_table(sc.links, T, n, rng["links"], dt=dt)
             if links_on else np.zeros((0, n, n), dtype=np.int32))
    wind = (disturbances.wind_table(sc.wind, t, n, rng["wind"]) if sc.wind.active
            else np.zeros((1, n, 3)))
    tables = loop_kernel.Tables(leader_ref=leader_refs, thrust_ff=thrust_ff,
                                sensor_error=sensor_error, links=links, wind=wind,
                                graph=graph_arrays(sc.graph, n),
                                formation_state=formation.new_state(n))
    m = sc.motors
    consts = loop_kernel.LoopConstants(
        mixer=mixer, graph=graph_params(sc.graph), dt_control=dt,
        plant=plant, max_cos_tilt=math.cos(math.radians(sc.sim.max_tilt_deg)),
        max_distance=float(sc.sim.max_distance), min_altitude=float(sc.sim.min_altitude),
        sensors_on=sensors_on, links_on=links_on,
        motors_on=m.active, motor_decay=math.exp(-dt / m.tau) if m.tau > 0 else 0.0,
        motor_max_step=m.rate_limit * dt if m.rate_limit > 0 else math.inf)
    return t, tables, consts
