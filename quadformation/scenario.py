"""Scenario files: the public face of the configuration layer (:mod:`quadformation.config`).

Every key has a default, a unit and a description where its section is declared;
``scenarios/README.md`` is generated from those declarations
(``python -m quadformation.scenario --write-readme``). Unknown keys, wrong types and
non-physical values raise :class:`~quadformation.errors.ScenarioError` naming the file
and the key.
"""

from __future__ import annotations

from quadformation.config.checks import MAX_SINE_ACCEL, MAX_STEPS, preflight_warnings  # noqa: F401
from quadformation.config.keys import README_MARKER, describe_schema, write_readme  # noqa: F401
from quadformation.config.loader import (MAX_FILE_BYTES, MAX_NESTING, SCENARIO_DIR,  # noqa: F401
                                         bundled_scenarios, load_scenario,
                                         scenario_from_dict)
from quadformation.config.scenario import (LOG_BUDGET_BYTES, TOP_LEVEL, Scenario,  # noqa: F401
                                           control_updates, input_table_bytes, law_log_size,
                                           log_bytes, sections)
from quadformation.config.sections import (MAX_FOLLOWERS, MAX_RULES, PATHS,  # noqa: F401
                                           ControlSection, FormationSection, FuzzySection,
                                           LeaderSection, OutputSection, SimSection,
                                           SineSection)
from quadformation.config.vehicle import MAX_THRUST_TO_WEIGHT  # noqa: F401


def __getattr__(name: str):
    if name == "SECTIONS":  # every table, plug-in laws' included (registered at run time)
        return sections()
    raise AttributeError(f"module 'quadformation.scenario' has no attribute {name!r}")


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--write-readme" in sys.argv:
        write_readme()
    else:
        print(describe_schema())
