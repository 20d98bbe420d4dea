"""crazyflow's batched, fused rollout on the CPU: many worlds of drones, one jitted call.

    python benchmarks/crazyflow_rollout.py [--worlds 100] [--drones 4] [--seconds 35]
        [--freq HZ] [--control attitude|state] [--devices 1] [--repeats 3] [--x64]

Standalone: it needs crazyflow (``pip install 'quadformation[bench]'``, or any environment
with ``crazyflow>=0.4``) and imports nothing from quadformation, so benchmarks/bench_sweep.py
can run it with another interpreter. JAX is pinned to the CPU (``JAX_PLATFORMS=cpu``).

What it times is crazyflow's own fastest path: ``Sim.step(n_steps)``, which is one
``jax.jit`` of a ``jax.lax.scan`` over the whole step pipeline (controllers, rotor clip,
integration, floor clip) for every world and drone at once. The scan is compiled ahead of
time (``lower(...).compile()``, not timed, reported as ``compile_s``) for exactly the timed
number of steps, and the executable is then run from the same initial state ``--repeats``
times; the best wall time counts (``jax.block_until_ready`` on the result). The command is
set once before the rollout: a hover, either an attitude set-point (level, collective thrust
= m g; crazyflow's default ``attitude`` control) or a state set-point (hold the start
position; ``state``). Every drone starts 1 m above the floor on crazyflow's own grid with its
rotors at hover speed, so a hover stays clear of the floor clip; the final heights are
printed as a sanity check (the attitude hover is open loop in height, so it may drift).

``--devices N`` splits the worlds over N host devices (XLA's
``--xla_force_host_platform_device_count``) with crazyflow's own sharding (``Sim(mesh=)``),
its documented way to use more than one device; by default one device, where XLA's CPU
backend may still use more than one thread (``cores_busy`` = CPU s / wall s says how many).

Prints ONE JSON line: worlds, drones, physics_hz, control, control_hz, sim_seconds, n_steps,
wall_s (best), wall_s_all, cpu_s and cores_busy (of the best repeat), aggregate_rtf
(worlds * sim_seconds / wall_s), per_world_rtf, rtf_per_cpu_s (world-seconds per CPU
second), compile_s, build_s, versions, devices, dtype, dynamics, integrator, drone and
the final-height check.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

HOVER_HEIGHT_M = 1.0  # start (and hold) height of every drone, m; clear of the floor clip


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=100, help="parallel worlds (default 100)")
    ap.add_argument("--drones", type=int, default=4, help="drones per world (default 4)")
    ap.add_argument("--seconds", type=float, default=35.0,
                    help="simulated seconds per world (default 35, the x case)")
    ap.add_argument("--freq", type=int, default=None,
                    help="physics steps per second (default: crazyflow's own Sim default)")
    ap.add_argument("--control", choices=("attitude", "state"), default=None,
                    help="control interface, set once (default: crazyflow's own default)")
    ap.add_argument("--devices", type=int, default=1,
                    help="host devices to shard the worlds over (default 1)")
    ap.add_argument("--repeats", type=int, default=3, help="timed rollouts, best counts")
    ap.add_argument("--x64", action="store_true",
                    help="double precision (crazyflow's default is float32)")
    args = ap.parse_args(argv)
    for name in ("worlds", "drones", "devices", "repeats"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.seconds <= 0:
        ap.error(f"--seconds must be > 0, got {args.seconds}")
    if args.freq is not None and args.freq < 1:
        ap.error(f"--freq must be >= 1 Hz, got {args.freq}")
    if args.worlds % args.devices:
        ap.error(f"--worlds ({args.worlds}) must be a multiple of --devices ({args.devices})")
    return args


def pin_cpu(devices: int) -> None:
    """Pin JAX to the CPU with ``devices`` host devices; must run before jax is imported."""
    if "jax" in sys.modules:
        raise RuntimeError("pin_cpu must run before jax is imported")
    os.environ["JAX_PLATFORMS"] = "cpu"
    if devices > 1:
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={devices}"


def hover_thrust(sim) -> float:
    """Collective thrust that holds one drone's weight, N."""
    params = sim.data.params
    return float(params.mass.reshape(-1)[0]) * -float(params.gravity_vec.reshape(-1)[2])


def hover_rotor_vel(sim):
    """Rotor speed (RPM) at which the four rotors carry the drone's weight.

    The rotors start at rest in crazyflow; spun up to hover speed, a hover command holds the
    drones in the air instead of letting them sag while the rotors spin up.
    """
    import numpy as np
    from crazyflow.control.transform import motor_force2rotor_vel

    rpm2thrust = np.asarray(sim.data.params.rpm2thrust).reshape(-1, 3)[0]
    return float(motor_force2rotor_vel(np.asarray([hover_thrust(sim) / 4]), rpm2thrust)[0])


def hover_command(sim, control: str):
    """The (worlds, drones, k) command of a hover at the drones' start positions.

    Parameters
    ----------
    sim : crazyflow.Sim
        The built simulation (its data gives the start positions and the drone mass).
    control : str
        ``"attitude"``: [roll, pitch, yaw (rad), collective thrust (N)] = [0, 0, 0, m g].
        ``"state"``: [pos (m), vel, acc, quat (x, y, z, w), body rates] holding the start
        position, level, at rest.
    """
    import jax.numpy as jnp

    data = sim.data
    if control == "attitude":
        cmd = jnp.zeros((sim.n_worlds, sim.n_drones, 4), dtype=data.states.pos.dtype)
        return cmd.at[..., 3].set(hover_thrust(sim))
    cmd = jnp.zeros((sim.n_worlds, sim.n_drones, 16), dtype=data.states.pos.dtype)
    cmd = cmd.at[..., 0:3].set(data.states.pos)
    return cmd.at[..., 12].set(1.0)  # identity quaternion, scalar last


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    pin_cpu(args.devices)

    import inspect

    t0 = time.perf_counter()
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    import crazyflow
    from crazyflow import Control, Sim
    from crazyflow.sim.sharding import world_mesh

    import_s = time.perf_counter() - t0
    defaults = {k: p.default for k, p in inspect.signature(Sim).parameters.items()}
    freq = args.freq or defaults["freq"]
    control = args.control or str(Control.default)
    n_steps = round(args.seconds * freq)
    sim_seconds = n_steps / freq

    t0 = time.perf_counter()
    mesh = world_mesh(jax.devices()[: args.devices]) if args.devices > 1 else None
    sim = Sim(n_worlds=args.worlds, n_drones=args.drones, control=control, freq=freq,
              device="cpu", mesh=mesh)
    states = sim.data.states
    sim.data = sim.data.replace(states=states.replace(
        pos=states.pos.at[..., 2].set(HOVER_HEIGHT_M),
        rotor_vel=states.rotor_vel.at[...].set(hover_rotor_vel(sim))))
    cmd = hover_command(sim, control)
    if control == "attitude":
        sim.attitude_control(cmd)
    else:
        sim.state_control(cmd)
    data0 = jax.block_until_ready(sim.data)
    build_s = time.perf_counter() - t0

    # sim._step is the jitted lax.scan that Sim.step(n_steps) calls, n_steps static.
    t0 = time.perf_counter()
    rollout = sim._step.lower(data0, n_steps=n_steps).compile()
    compile_s = time.perf_counter() - t0

    walls, cpus = [], []
    for _ in range(args.repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        out = jax.block_until_ready(rollout(data0))
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    best = min(range(args.repeats), key=walls.__getitem__)
    wall, cpu = walls[best], cpus[best]

    import numpy as np

    z = np.asarray(out.states.pos[..., 2])
    steps_done = int(np.asarray(out.core.steps).reshape(-1)[0])
    control_hz = (sim.data.controls.state.freq if control == "state"
                  else sim.data.controls.attitude.freq)
    print(json.dumps({
        "simulator": "crazyflow",
        "worlds": args.worlds, "drones": args.drones,
        "physics_hz": freq, "physics_hz_is_default": args.freq is None,
        "control": control, "control_hz": control_hz,
        "force_torque_hz": sim.data.controls.force_torque.freq,
        "sim_seconds": sim_seconds, "n_steps": n_steps, "steps_done": steps_done,
        "repeats": args.repeats, "wall_s": wall, "wall_s_all": walls,
        "cpu_s": cpu, "cores_busy": cpu / wall,
        "aggregate_rtf": args.worlds * sim_seconds / wall,
        "per_world_rtf": sim_seconds / wall,
        "rtf_per_cpu_s": args.worlds * sim_seconds / cpu,
        "compile_s": compile_s, "build_s": build_s, "import_s": import_s,
        "crazyflow": crazyflow.__version__, "jax": jax.__version__,
        "jax_devices": [str(d) for d in jax.devices()], "devices_used": args.devices,
        "dtype": str(data0.states.pos.dtype),
        "dynamics": str(sim.dynamics), "integrator": str(sim.integrator),
        "drone": str(sim.drone),
        "method": "Sim._step (jit of lax.scan over the step pipeline), AOT-compiled",
        "final_z_m": {"min": float(z.min()), "max": float(z.max()),
                      "finite": bool(np.isfinite(z).all())},
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "load_average": os.getloadavg()[0],
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
