"""Rendering of episodes: an off-screen, annotated GIF of one episode (:mod:`~highway_lc.experiments.rendering.gif`).

The package imports none of its modules.
"""
