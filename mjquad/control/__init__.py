"""Controllers: the protocol, the thesis's consensus law (5.1)-(5.4), torque maps, gains and virtual
leaders. Pure numpy; never imports mujoco.
"""
