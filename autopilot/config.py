"""Named boat parameter sets of the controller: the HEU-3 Nomoto models built from ``usvcore.boats`` (the one source
of K, T, U and the particulars, shared with the simulator), and the rudder limits the controller plans with.

``HEU3_PAPER`` is the paper's identified model read literally (K = 24.1592, reproduces Fig. 6).
``HEU3`` is the physically sensible reading of the same identification (K in (deg/s)/rad -> 1/s), the default
for the simulator and the companion (see docs/design/paper.md#units-of-k).
"""

from __future__ import annotations

import math

from autopilot.nomoto import NomotoModel
from usvcore.boats import HEU3_CRUISE_SPEED_M_S, HEU3_K_1_S, HEU3_PAPER_K_1_S, HEU3_T_S

HEU3_PAPER = NomotoModel(K=HEU3_PAPER_K_1_S, T=HEU3_T_S, U=HEU3_CRUISE_SPEED_M_S)
HEU3 = NomotoModel(K=HEU3_K_1_S, T=HEU3_T_S, U=HEU3_CRUISE_SPEED_M_S)

#: rudder limits the paper leaves open: +/-35 deg and a servo rate of a few tens of deg/s
#: (docs/design/paper.md#rudder-limits)
RUDDER_LIMIT_RAD = math.radians(35.0)
RUDDER_RATE_LIMIT_RAD_S = math.radians(40.0)
