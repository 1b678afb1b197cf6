"""The thesis reproduction: chapter-6 experiments and ``mjquad reproduce``.
"""
