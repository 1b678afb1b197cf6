"""Off-screen rendering (EGL, imageio-ffmpeg) and paper figures (matplotlib), from saved results only.
"""
