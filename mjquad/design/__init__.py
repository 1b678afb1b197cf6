"""Gain design and analysis: the LMIs of Theorems 1 and 2 (cvxpy + Clarabel), tau_max, exact delay
margins, the bound (4.27) and scans. Never imports mujoco.
"""
