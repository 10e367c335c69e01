"""Integrations with the tools users already train and scale with: rl-zoo3 (``zoo``) and Ray (``ray_*``).

Each module imports its tool lazily, so the package works without the optional extras.
"""
