"""Formation strategies: the registry, the seam, the graph and the built-in strategies.

Public names (light to import; the numba-backed ones load on first use):

- :class:`Formation`, :func:`register`, :func:`get_formation`, :func:`formation_names`,
  :func:`formations`, :func:`problems` -- the registry
  (:mod:`quadformation.config.strategies`); plug-ins add strategies through the
  entry-point group ``quadformation.formations``.
- :class:`CompiledFormation`, :func:`leader_entries`, :func:`hears_leader`,
  -- the compiled seam (:mod:`quadformation.formations.base`): a per-follower numba
  kernel; :class:`FollowerReferences` runs one over a batch from NumPy.
- :class:`HostFormation` -- plain-Python strategies (:mod:`quadformation.formations.host`).
- :mod:`quadformation.formations.graph` -- the communication graph (``[graph]``).
- :mod:`quadformation.formations.potential` (the paper's potential fields) and
  :mod:`quadformation.formations.offsets` (Eq. 27), declared in
  :mod:`quadformation.formations.builtin`.

docs/extending.md shows how to add a strategy.
"""

from __future__ import annotations

import importlib

from quadformation.config.strategies import (Formation, FormationError, formation_names,
                                             formations, get_formation, problems, register,
                                             register_formation, unregister)

_LAZY = {"CompiledFormation": "quadformation.formations.base",
         "leader_entries": "quadformation.formations.base",
         "hears_leader": "quadformation.formations.base",
         "FollowerReferences": "quadformation.formations.references",
         "HostFormation": "quadformation.formations.host",
         "build_formation": "quadformation.formations.build",
         "complete_neighbours": "quadformation.formations.base",
         "kernel": "quadformation.jit"}

__all__ = ["Formation", "FormationError", "formation_names", "formations", "get_formation",
           "problems", "register", "register_formation", "unregister", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'quadformation.formations' has no attribute {name!r}")
