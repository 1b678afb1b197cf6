import os

# Headless everywhere: set before mujoco / dm_control / matplotlib are imported by any test.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("MPLBACKEND", "Agg")
