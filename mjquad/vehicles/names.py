"""Every MJCF name and asset path the Python uses, in one place (tested to resolve).

The vehicle asset is ``assets/quadrotor/hummingbird.xml``; the arena is ``scene.xml`` beside it.
In a fleet, agent ``i`` is the vehicle model attached under the namescope ``quad_{i}``, so its
elements are named ``quad_{i}/<name>`` (dm_control.mjcf's separator is ``/``). The attachment
frame (the body that carries the free joint) is ``quad_{i}/``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

# The package's assets/: the top-level assets/ folder (a symlink in the repository, files in the wheel).
ASSET_DIR = Path(str(resources.files("mjquad") / "assets" / "quadrotor"))
VEHICLE_XML = ASSET_DIR / "hummingbird.xml"
SCENE_XML = ASSET_DIR / "scene.xml"

# --- vehicle (hummingbird.xml), unprefixed ---
VEHICLE_BODY = "hummingbird"  # carries the explicit inertial (mass, inertia)
IMU_SITE = "imu"  # at the centre of mass; the four motors act on it
ACTUATORS = ("thrust", "roll", "pitch", "yaw")  # ctrl order: T [N], tau_x, tau_y, tau_z [N m]
# rotor actuators (fleet.actuation = "rotors"), ctrl order: one rotor thrust [N] each, at the site of the same name
ROTOR_ACTUATORS = ("rotor_front", "rotor_left", "rotor_back", "rotor_right")
MOTOR_TAU_DOWN = "motor_tau_down"  # <custom><numeric>: the spin-down time constant [s]
HULL_MATERIAL = "hull"  # recoloured for the leader
VISUAL_CLASS = "visual"
COLLISION_CLASS = "collision"
HOVER_KEY = "hover"

# --- the Crazyflie 2.x (assets/crazyflie2/crazyflie2.xml): X frame, motors m1..m4 as Bitcraze numbers them ---
CRAZYFLIE_DIR = Path(str(resources.files("mjquad") / "assets" / "crazyflie2"))
CRAZYFLIE_XML = CRAZYFLIE_DIR / "crazyflie2.xml"
CRAZYFLIE_SCENE_XML = CRAZYFLIE_DIR / "scene.xml"
CRAZYFLIE_BODY = "crazyflie2"
CRAZYFLIE_ROTOR_ACTUATORS = ("m1", "m2", "m3", "m4")
CRAZYFLIE_MODEL_ASSET = "crazyflie2"  # its scene.xml's <model> asset

# --- arena (scene.xml) ---
FLOOR_GEOM = "floor"
CONTACT_SENSOR = "contacts"  # the fleet's contact sensor: data="found", every contact (mjquad.vehicles.contacts)
WORKSPACE_CAMERA = "workspace"  # fixed, looks at x, y in [-10, 10], z in [0, 10]
TRACK_CAMERA = "track"  # trackcom camera on the standalone vehicle (scene.xml only)
STANDALONE_BODY = "vehicle"  # scene.xml's free body holding one vehicle; dropped by the fleet
STANDALONE_PREFIX = "vehicle/"  # scene.xml attaches hummingbird.xml with this prefix
STANDALONE_MODEL_ASSET = "hummingbird"  # scene.xml's <model> asset
FLEET_TRACK_CAMERA = "track"  # the fleet's trackcom camera (follows the fleet's centre of mass)

# --- fleet ---
AGENT_PREFIX = "quad_{i}"
SEP = "/"


def agent(i: int) -> str:
    """Namescope of agent ``i`` (0 = leader): ``quad_{i}``."""
    return AGENT_PREFIX.format(i=i)


def scoped(i: int, name: str) -> str:
    """Full name of element ``name`` of agent ``i`` in a compiled fleet, e.g. ``quad_0/imu``."""
    return f"{agent(i)}{SEP}{name}"


def frame_body(i: int) -> str:
    """The attachment frame of agent ``i``: the body with its free joint (``quad_{i}/``)."""
    return f"{agent(i)}{SEP}"
