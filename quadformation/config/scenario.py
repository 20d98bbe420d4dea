"""A validated scenario: every section of the run, with its defaults filled in.

:class:`Scenario` holds one :class:`~quadformation.config.fields.Section` per table: the
scenario's own (:data:`CORE_HEAD`, :data:`CORE_TAIL`) and every registered law's
(``[lqr]``, ``[pid]``, a plug-in's), in file order; ``sc.sim``, ``sc.pid``, ``sc.mylaw``
read them. Derived values (the follower start, the rule base, the leader's path, the
log's size) are computed from the sections on demand.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from quadformation.config.disturbances import SECTIONS as DISTURBANCES
from quadformation.config.graph import GraphSection
from quadformation.config.registry import BUILTIN, get_law, law_sections, laws
from quadformation.config.strategies import BUILTIN as BUILTIN_FORMATIONS
from quadformation.config.strategies import formation_sections, formations, get_formation
from quadformation.config.sections import (ControlSection, FormationSection, FuzzySection,
                                           LeaderSection, OutputSection, SimSection)
from quadformation.config.vehicle import DEFAULT_VEHICLE, AeroSwitches, QuadrotorParams
from quadformation.config.video import VideoOptions
from quadformation.layout import NX

#: Largest log a run may preallocate (the time-major arrays of every drone).
LOG_BUDGET_BYTES = 4 * 2**30
#: The scenario's own sections before the laws' tables, and after them (file order).
CORE_HEAD: dict[str, type] = {"sim": SimSection, "quadrotor": QuadrotorParams,
                              "aero": AeroSwitches, "fuzzy": FuzzySection}
CORE_TAIL: dict[str, type] = {"control": ControlSection, "leader": LeaderSection,
                              "formation": FormationSection, "graph": GraphSection,
                              "output": OutputSection,
                              "video": VideoOptions, **DISTURBANCES}
#: Defaults of the top-level keys (the loader's, and the key table's "default" column); the
#: name's is the scenario file's stem.
TOP_DEFAULTS = {"description": "", "seed": 0, "vehicle": DEFAULT_VEHICLE}
TOP_LEVEL = {"name": "scenario name (default: the file name)",
             "description": "one line shown by `quadformation list`",
             "seed": "seed of every random draw (int >= 0): each feature (wind, sensors, links) "
                     "draws from its own generator derived from it (numpy SeedSequence.spawn), "
                     "so the same seed re-flies a noisy run exactly; flights without random "
                     "features draw nothing",
             "vehicle": "the [quadrotor] parameter set the others override: a bundled "
                        "vehicle (table1: the paper's Table 1 quadrotor, the default; "
                        "crazyflie2: a Crazyflie 2.x, docs/vehicles.md) or the path of a "
                        "vehicle .toml file (relative to the scenario file; given by --set, to the "
                        "current folder)"}


def sections() -> dict[str, type]:
    """Every scenario table and its Section class, in file order: the scenario's own and
    those of every registered law and formation strategy (plug-ins included)."""
    return {**CORE_HEAD, **law_sections(), **formation_sections(), **CORE_TAIL}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: every section with defaults filled in.

    Attributes
    ----------
    name, description : as in the file.
    seed : seed of every random draw.
    tables : every section by table name (``sc.sim`` reads ``tables["sim"]``).
    source : the file (and ``--set`` keys) it was loaded from, named in errors.
    """

    name: str
    description: str
    seed: int
    tables: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    vehicle: str = DEFAULT_VEHICLE

    def __getattr__(self, name: str):
        if name.startswith("_") or name == "tables":
            raise AttributeError(name)
        try:
            return self.tables[name]
        except KeyError:
            raise AttributeError(f"the scenario has no section [{name}]") from None

    def replace(self, **changes) -> "Scenario":
        """A copy with top-level values or whole sections replaced (``sim=...``)."""
        top = {k: changes.pop(k) for k in ("name", "description", "seed", "source", "vehicle")
               if k in changes}
        unknown = set(changes) - set(self.tables)
        if unknown:
            raise TypeError(f"no section(s) {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, tables={**self.tables, **changes}, **top)

    @property
    def law(self):
        """The registered :class:`~quadformation.config.registry.Law` of ``control.law``."""
        return get_law(self.control.law)

    @property
    def strategy(self):
        """The registered :class:`~quadformation.config.strategies.Formation` of
        ``formation.mode``."""
        return get_formation(self.formation.mode)

    # Derived values --------------------------------------------------------------
    @property
    def n_followers(self) -> int:
        f = self.formation
        return len(f.followers) if f.followers else f.n_followers

    @property
    def follower_start(self):
        """(n, 3) m initial follower positions."""
        import numpy as np

        from quadformation.geometry import polygon_offsets

        f = self.formation
        if f.followers:
            return np.asarray(f.followers, dtype=float)
        return np.asarray(self.leader.start) + polygon_offsets(f.radius, f.n_followers,
                                                               phase=-np.pi / 2)

    @property
    def initial_positions(self):
        """(1 + n, 3) m, leader first."""
        import numpy as np

        return np.vstack([np.asarray(self.leader.start, dtype=float), self.follower_start])

    @property
    def d(self) -> float:
        from quadformation.geometry import neighbour_distance

        f = self.formation
        if math.isnan(f.neighbour_distance):
            return neighbour_distance(f.radius, self.n_followers)
        return f.neighbour_distance

    def formation_config(self):
        """The formation layer's :class:`~quadformation.formation.FormationConfig`."""
        import numpy as np

        from quadformation.config.formation import FormationConfig
        from quadformation.geometry import polygon_offsets

        f = self.formation
        if f.offsets:
            offsets = np.asarray(f.offsets, dtype=float)
        else:
            # A polygon whose vertices go to the followers in the order they start around
            # the leader, the first at its own bearing: nobody crosses the formation.
            rel = self.follower_start - np.asarray(self.leader.start, dtype=float)
            bearing = np.arctan2(rel[:, 1], rel[:, 0])
            order = np.argsort(bearing, kind="stable")
            offsets = np.empty((self.n_followers, 3))
            offsets[order] = polygon_offsets(f.radius, self.n_followers,
                                             phase=float(bearing[order[0]]))
        return FormationConfig(mode=f.mode, radius=f.radius, neighbour_distance=self.d,
                               k_att=f.k_att, k_rep=f.k_rep, k_damp=f.k_damp, offsets=offsets,
                               plane_gain=f.plane_gain)

    def rule_base(self):
        """The ``[fuzzy]`` rule base (:class:`~quadformation.fuzzy.RuleBase`)."""
        import numpy as np

        from quadformation.config.rules import RuleBase

        z = self.fuzzy
        return RuleBase.make(
            z.rule_base, tilt_deg=z.tilt_spacing_deg, yaw_deg=z.yaw_spacing_deg,
            sigma_tilt_deg=None if math.isnan(z.sigma_tilt_deg) else z.sigma_tilt_deg,
            sigma_yaw_deg=None if math.isnan(z.sigma_yaw_deg) else z.sigma_yaw_deg,
            centres_deg=np.asarray(z.centres_deg) if z.centres_deg else None)

    def leader_path(self):
        """The leader's path (:mod:`quadformation.references`)."""
        import numpy as np

        from quadformation.references import SinePath, WaypointPath, step_waypoints

        ld = self.leader
        start = np.asarray(ld.start, dtype=float)
        if ld.path == "sine":
            s = ld.sine
            return SinePath(centre=np.asarray(s.centre), amplitude=np.asarray(s.amplitude),
                            omega=np.asarray(s.omega), phase=np.asarray(s.phase), hold=ld.hold)
        if ld.path == "steps":
            wp = step_waypoints(start, np.asarray(ld.goal, dtype=float), ld.step)
        else:
            wp = np.vstack([start, np.asarray(ld.waypoints, dtype=float).reshape(-1, 3)])
        return WaypointPath(waypoints=wp, move_time=ld.move_time, dwell=ld.dwell, hold=ld.hold)

    @property
    def substeps(self) -> int:
        return int(round(1.0 / (self.sim.control_rate * self.sim.timestep)))

    def output_dir(self, override: str | None = None) -> Path:
        if override:
            return Path(override)
        if self.output.dir:
            return Path(self.output.dir)
        return Path("renders") / self.name

    def written_tables(self) -> list[str]:
        """The tables a resolved scenario writes: the scenario's own, the built-in laws' and
        strategies', and a plug-in's when it is selected or not at its defaults."""
        own, selected = set(), set()
        for registered, builtin, chosen in ((laws(), BUILTIN, self.control.law),
                                            (formations(), BUILTIN_FORMATIONS,
                                             self.formation.mode)):
            own |= {t for name in builtin if name in registered
                    for t in registered[name].sections}
            item = registered.get(chosen)
            selected |= set(item.sections) if item is not None else set()
        return [t for t in self.tables if t in CORE_HEAD or t in CORE_TAIL or t in own
                or t in selected or self.tables[t] != type(self.tables[t])()]

    def resolved(self) -> dict:
        """The scenario as a plain dict with every computed default written out."""
        import numpy as np

        from quadformation.config.disturbances import resolved_section

        def plain(obj):
            if dataclasses.is_dataclass(obj):
                return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
            if isinstance(obj, np.ndarray):
                return obj.tolist()
            if isinstance(obj, list):
                return [plain(v) for v in obj]
            return obj
        out: dict[str, Any] = {"name": self.name, "description": self.description,
                               "seed": self.seed}
        # the quadrotor values below are written out anyway: a bundled vehicle is named
        # (it reloads anywhere), a file of one's own is not needed to reload (its path is
        # this machine's; write_scenario notes it)
        if self.vehicle != "table1" and not self.vehicle.endswith(".toml"):
            out["vehicle"] = self.vehicle
        for key in self.written_tables():
            section = self.tables[key]
            out[key] = plain(resolved_section(section) if key in DISTURBANCES else section)
        rb = self.rule_base()
        out["fuzzy"]["sigma_tilt_deg"] = float(np.rad2deg(rb.sigmas[0]))
        out["fuzzy"]["sigma_yaw_deg"] = float(np.rad2deg(rb.sigmas[2]))
        out["formation"]["neighbour_distance"] = self.d
        out["formation"]["followers"] = self.follower_start.tolist()
        out["formation"]["n_followers"] = self.n_followers
        out["formation"]["offsets"] = self.formation_config().offsets.tolist()
        return out


# --- sizes of a flight ------------------------------------------------------------------

def control_updates(sc: Scenario) -> int:
    """Rows of the flight's log: control updates including t = 0, the one run-length
    formula (the flight's times are ``arange(control_updates(sc)) / control_rate``)."""
    return int(round(sc.sim.duration / (1.0 / sc.sim.control_rate))) + 1


def input_table_bytes(sc: Scenario) -> int:
    """Memory of the disturbance tables computed ahead of the flight, bytes."""
    T, n = control_updates(sc), 1 + sc.n_followers
    return T * n * ((NX * 8 if sc.sensors.active else 0) + (n * 4 if sc.links.active else 0)
                    + (3 * 8 if sc.wind.active else 0))


def law_log_size(sc: Scenario) -> int:
    """Entries the control law logs per drone and update (the PDC: its rule count)."""
    return sc.law.log_entries(sc)


def log_bytes(sc: Scenario, law_log_entries: int | None = None) -> int:
    """Size of the flight's log, bytes, from the log's own layout (:mod:`logstore`); the
    law's log width is its registered law's unless given (a law flown from Python)."""
    from quadformation import logstore

    width = law_log_size(sc) if law_log_entries is None else law_log_entries
    return control_updates(sc) * logstore.bytes_per_row(
        1 + sc.n_followers, width, measured=sc.sensors.active)
