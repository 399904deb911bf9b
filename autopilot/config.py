"""Named boat parameter sets: one source of truth for K, T, U and the boat's particulars.

``HEU3_PAPER`` is the paper's identified model read literally (K = 24.1592, reproduces Fig. 6).
``HEU3`` is the physically sensible reading of the same identification (K in (deg/s)/rad -> 1/s), the default
for the simulator and the companion (see docs/design/paper.md#units-of-k).
"""

from __future__ import annotations

import math

from autopilot.nomoto import NomotoModel

HEU3_PAPER = NomotoModel(K=24.1592, T=0.4073, U=1.55)
HEU3 = NomotoModel(K=24.1592 * math.pi / 180.0, T=0.4073, U=1.55)

#: HEU-3 principal particulars (Table I)
HEU3_LENGTH_M = 2.20
HEU3_BEAM_M = 0.67
HEU3_DRAFT_M = 0.56
HEU3_MASS_KG = 67.0
HEU3_INERTIA_KG_M2 = 5.4

#: rudder limits the paper leaves open: +/-35 deg and a servo rate of a few tens of deg/s
#: (docs/design/paper.md#rudder-limits)
RUDDER_LIMIT_RAD = math.radians(35.0)
RUDDER_RATE_LIMIT_RAD_S = math.radians(40.0)
