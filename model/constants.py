"""Physical constants every bouncelab library shares, defined once.

At the bottom of the house with :mod:`model.errors`: it imports nothing, and
``model``, ``acoustics`` and ``dsmc`` read these names from here (and only here).

* :data:`G_MPS2`: the gravitational acceleration of Eq. (2), ``V_i = (g/2)(tau_i -
  tau_{i-1})``; the seed paper (Sec. 2.1, below Eq. (2)) uses ``g = 9.81 m/s^2``
  (printed there as "g = -9.81 m/s": the sign is the downward direction, the unit is
  m/s^2).
* :data:`PAPER_BETA`: the material constant ``beta`` of Eq. (9), fitted to the
  steel-ball data (seed paper Sec. 2.2, below Eq. (9); its Ref. [38]).
* :data:`PADE14_NUM`, :data:`PADE14_DEN`: the universal (material independent)
  coefficients of the Padé [1/4] approximant of Eq. (9), ``eps = (1 + c1 v*) / (1 + b1
  v* + b2 v*^2 + b3 v*^3 + b4 v*^4)``, ``v* = beta^(1/2) v^(1/10)``, with c1 = b1 =
  0.501086, b2 = 1.15345, b3 = 0.577977, b4 = 0.532178 (seed paper Eq. (9)).
* :data:`PADE36_NUM`, :data:`PADE36_DEN`: the Padé [3/6] approximant of the same
  series (Müller & Pöschel 2011), accurate to larger ``v*``.
* :data:`C1_SERIES`: the leading coefficient of the exact series, ``eps = 1 - C1 beta
  v^(1/5) + ...``; for the Padé [1/4] it is ``b2`` (the linear coefficients of numerator
  and denominator cancel; derived in :mod:`model.cor`).
* :data:`V_MIN_MPS`, :data:`MAX_IMPACTS`: when a simulated drop ends (the defaults of
  :func:`model.bounce.simulate_drops`, :func:`model.rough_bounce.bounce_rough_drop` and
  the ``[drop]`` scene section of :mod:`model.scene`). Not from the paper.

References
----------
Seed paper (Gunkelmann et al.), Eqs. (2) and (9), Secs. 2.1 and 2.2.
P. Müller and T. Pöschel, Phys. Rev. E 84, 021302 (2011).
"""

from __future__ import annotations

__all__ = [
    "G_MPS2",
    "PAPER_BETA",
    "PADE14_NUM",
    "PADE14_DEN",
    "PADE36_NUM",
    "PADE36_DEN",
    "C1_SERIES",
    "V_MIN_MPS",
    "MAX_IMPACTS",
]

G_MPS2 = 9.81  # m/s^2: standard gravity of Eq. (2), the analyse default
PAPER_BETA = 0.0467  # s^(1/5) m^(-1/5): Eq. (9) fitted to the seed paper's steel-ball data

# Padé [1/4], seed paper Eq. (9): coefficients of v*^0, v*^1, ... (c1 = b1)
PADE14_NUM = (1.0, 0.501086)
PADE14_DEN = (1.0, 0.501086, 1.15345, 0.577977, 0.532178)
# Padé [3/6], Müller & Pöschel (2011)
PADE36_NUM = (1.0, 1.07232, 0.574198, 0.141552)
PADE36_DEN = (1.0, 1.07232, 1.72765, 1.37842, 1.19449, 0.467273, 0.235585)

C1_SERIES = PADE14_DEN[2]  # 1.15345: eps = 1 - C1 beta v^(1/5) + O(v^(3/10))

# When a simulated drop ends (bouncelab's choices, not the paper's)
V_MIN_MPS = 0.1  # m/s: a rebound slower than this ends the drop (a 0.5 mm hop)
MAX_IMPACTS = 10_000  # impacts of one drop at most
