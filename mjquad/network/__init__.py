"""The communication layer: graphs and the thesis's L (4.6), delay and loss models, histories and
the delayed-message network. Pure numpy; never imports mujoco.
"""
