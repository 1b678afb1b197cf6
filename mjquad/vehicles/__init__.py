"""Vehicles and plants: vehicle specs and assets, the MJCF fleet (dm_control.mjcf), the MuJoCo plant
and the thesis's reference model (3.24).
"""
