"""Control laws: the registry, the controller seam, and the built-in laws.

Public names (light to import; the numba-backed ones load on first use):

- :class:`Law`, :func:`register`, :func:`get_law`, :func:`law_names`, :func:`laws`,
  :func:`problems` -- the registry (:mod:`quadformation.config.registry`); plug-ins add
  laws through the entry-point group ``quadformation.laws``.
- :class:`CompiledLaw`, :class:`Controller`, :func:`command` -- the compiled seam
  (:mod:`quadformation.laws.base`): a per-drone numba kernel.
- :class:`HostLaw`, :class:`HostController` -- plain-Python laws, called once per control
  update (:mod:`quadformation.laws.host`).

docs/extending.md shows each way to add a law.
"""

from __future__ import annotations

import importlib

from quadformation.config.registry import (Law, LawError, get_law, law_names, laws, problems,
                                           register, unregister)

_LAZY = {"CompiledLaw": "quadformation.laws.base", "Controller": "quadformation.laws.base",
         "ControlOutput": "quadformation.laws.base", "command": "quadformation.laws.base",
         "HostLaw": "quadformation.laws.host", "HostController": "quadformation.laws.host",
         "kernel": "quadformation.jit"}

__all__ = ["Law", "LawError", "get_law", "law_names", "laws", "problems", "register",
           "unregister", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'quadformation.laws' has no attribute {name!r}")
