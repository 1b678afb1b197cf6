"""Core types every layer shares: rotations (ZYX Euler, quaternions, W), errors, metrics, the
``Result`` of a run, progress bars and the process pool. Imports numpy only.
"""
