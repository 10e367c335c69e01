"""Simulation backends of the scenario: the fast highway-env road, SUMO, and the batched kernels."""
