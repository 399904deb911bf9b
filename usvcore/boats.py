"""The boats' data, one source for the controller's model (``autopilot.config``) and the simulator's defaults.

HEU-3 is the paper's boat: its identified first-order Nomoto steering model at cruise speed (rudder gain K, time
constant T, speed U) and its principal particulars (Table I). K as printed, 24.1592, reproduces Fig. 6 only when
read literally as 1/s (``HEU3_PAPER_K_1_S``); the physically sensible reading of the same identification is
(deg/s)/rad, converted to 1/s (``HEU3_K_1_S``), the default of the simulator and the companion (see the README,
"K's units").
"""

from __future__ import annotations

import math

#: HEU-3's Nomoto rudder gain as printed, read literally (1/s): the Fig. 6 study's
HEU3_PAPER_K_1_S = 24.1592
#: HEU-3's Nomoto rudder gain read as (deg/s)/rad, in 1/s: the physical one
HEU3_K_1_S = 24.1592 * math.pi / 180.0
#: HEU-3's Nomoto time constant (s) and the cruise speed K and T belong to (m/s)
HEU3_T_S = 0.4073
HEU3_CRUISE_SPEED_M_S = 1.55

#: HEU-3 principal particulars (Table I)
HEU3_LENGTH_M = 2.20
HEU3_BEAM_M = 0.67
HEU3_DRAFT_M = 0.56
HEU3_MASS_KG = 67.0
HEU3_INERTIA_KG_M2 = 5.4
