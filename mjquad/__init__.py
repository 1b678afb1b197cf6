"""mjquad: a MuJoCo testbed for quadcopter fleets under networked, delayed consensus control.

The control law, the delayed-message layer, the LMI design and the graph catalog are pure
numpy/cvxpy (``control``, ``network``, ``design``, ``topology``); MuJoCo enters only in
``fleet``, ``sim`` and ``render``.
"""

__version__ = "0.1.0"
