"""The closed loop: plant, network, controller and recorder stepped tick by tick.
"""
