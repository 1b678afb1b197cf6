"""The thesis's published numbers that mjquad reproduces, in one place (see ../shared/THESIS.md).

The model's own constants live beside the objects they parameterise, with their sources: the
published gain sets in :mod:`mjquad.control.gains` (Table 5.5, Table 6.1, sections 5.2 and 5.3),
g = 9.8 m/s^2 and the yaw PD (5.1) in :mod:`mjquad.control.thesis` and :mod:`mjquad.control.gains`,
the initial conditions of Table 5.1 and (5.6) in :mod:`mjquad.scenario.config`.
"""

# Tables 5.2-5.4: tau_max [ms] of Theorem 1 per topology, theta = 1.
TAU_MAX_MS = {"a": 608, "b": 732, "c": 863, "d": 999, "e": 636, "f": 768, "g": 863, "h": 636,
              "i": 797, "j": 909, "k": 767}
# Tables 5.2-5.4: t_c [s] at tau = 0.5 s, Table 5.1 initial conditions, cutoff 0.1 m.
TC_S = {"a": 61.0, "b": 46.0, "c": 43.2, "d": 27.7, "e": 60.8, "f": 44.7, "g": 42.7, "h": 61.7, "i": 44.2,
        "j": 50.9, "k": 51.1}
GAINS_AT_05 = {"e": "thesis-e-0.5", "f": "thesis-f-0.5"}  # published: Table 5.5 (tau 0.5), section 5.2
RING6_TC = 86.3  # s, section 5.3: ring(6), tau = 0.3 s, (5.6), cutoff 0.5 m
CASE2_FAIL = 1.33  # s, section 5.4.2: the 0.5 s design fails beyond this actual delay
TABLE_5_5_TAUS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)  # s
FAILURE_TAU = 0.43  # s, section 6.2.1: the Theorem-2 gains fail beyond this nominal delay
D_SPREAD = 0.025  # 2.5 %, section 6.2.2: the spread of results over the delay bound d
