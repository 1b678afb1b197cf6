"""Benchmarks: ratios against baselines measured in the same run (``mjquad bench``).
"""
