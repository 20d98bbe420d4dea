"""Obstacles as data: a scenario's primitives, their closed-form distances, the collisions.

- :mod:`.distance`: the signed distance from a point to each primitive (compiled kernels)
  and the compiled obstacle table;
- :mod:`.field`: a scenario's obstacles (its ``[[obstacles]]`` entries, the wall and the
  seeded forest) and the checks before a flight;
- :mod:`.collisions`: collisions and clearances of a flown log.

The keys are declared in :mod:`quadformation.config.obstacles`; docs/obstacles.md.
"""

from quadformation.obstacles.distance import (BOX, CAPSULE, CYLINDER, SPHERE,  # noqa: F401
                                              ObstacleTable, empty_table, nearest_obstacle,
                                              signed_distance_of)
from quadformation.obstacles.field import (Obstacle, Obstacles, PlacementError,  # noqa: F401
                                           check_obstacles, collision_checked,
                                           collision_radius, has_obstacles,
                                           scenario_obstacles)
