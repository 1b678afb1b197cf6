"""Off-screen rendering (EGL, mediapy) and paper figures (matplotlib), from saved results only.
"""
