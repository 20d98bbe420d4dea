"""The safety filter: barrier certificates for double integrators on the followers'
references (``[safety]``; docs/obstacles.md).

- :mod:`.qp`: the nearest safe input, a small QP solved exactly by a compiled active-set
  method (no solver needed in flight);
- :mod:`.barrier`: the barrier rows (pairs, leader, obstacles), the centralized and
  decentralized filters, the reference change.
"""

from quadformation.safety.barrier import (CENTRALIZED, DECENTRALIZED, OFF,  # noqa: F401
                                          SafetyParams, build_rows, filter_references,
                                          safety_params, safety_work)
from quadformation.safety.qp import QPWork, nearest_safe, qp_work  # noqa: F401
