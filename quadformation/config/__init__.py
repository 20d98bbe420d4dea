"""The configuration layer: every scenario section declared once, validated one way.

- :func:`key` declares a field (default, unit, doc, kind, choices, bounds, source);
  :class:`Section` is the base of every section; :class:`FieldError` what it raises.
- :mod:`.vehicle`, :mod:`.sections`, :mod:`.disturbances`, :mod:`.video`: the scenario's
  own sections; a law's tables are declared with the law (:mod:`quadformation.laws`).
- :mod:`.registry`: the registry of laws (entry points ``quadformation.laws``).
- :mod:`.scenario` (the :class:`Scenario` type), :mod:`.loader` (files and ``--set``),
  :mod:`.checks` (rules across sections), :mod:`.keys` (the key table).

Importing it imports neither MuJoCo, numba nor python-control.
"""

from quadformation.config.fields import FieldError, Section, check_value, key, subsection

__all__ = ["FieldError", "Section", "check_value", "key", "subsection"]
