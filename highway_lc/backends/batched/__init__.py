"""The batched backend: every env of a process in one struct-of-arrays state, stepped by compiled kernels.

Modules by concept: :mod:`.geometry` (the road network as arrays, lane formulas), :mod:`.state` (the
arrays and parameters), :mod:`.traffic` (IDM / MOBIL traffic, kinematics, collisions, inflow and
removal), :mod:`.ego` (the lane-changing ego), :mod:`.simulation` (one decision: steps, observation,
reward), :mod:`.batch` (the Python driver).
"""
