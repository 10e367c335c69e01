"""The fast road's collision broad phase: a sort and sweep along x that keeps every pair the stock
spherical pre-check could pass, in the stock loop's order."""

from __future__ import annotations

import math

from highway_env.vehicle.objects import RoadObject


def collision_candidates(vehicles: list, objects: list, dt: float) -> list[tuple[int, int]] | None:
    """Pairs (i, j) in stock order that can pass the stock spherical pre-check, or None to run
    the stock loop (unknown collision code, non-finite state)."""
    items = vehicles + objects
    n = len(vehicles)
    if n == 0:
        return []
    for o in items:
        t = type(o)
        if t.handle_collisions is not RoadObject.handle_collisions or t._is_colliding is not RoadObject._is_colliding:
            return None
    xs = [float(o.position[0]) for o in items]
    diag = max(float(o.diagonal) for o in items)
    reach = max(float(v.speed) * dt for v in vehicles)
    if not all(map(math.isfinite, xs)) or not math.isfinite(diag) or not math.isfinite(reach):
        return None
    # distance > (d_i + d_j) / 2 + speed_i * dt is implied by |dx| > max_diag + max(speed * dt, 0).
    radius = diag + max(reach, 0.0) + 1e-6 * (1.0 + max(abs(x) for x in xs))
    order = sorted(range(len(items)), key=xs.__getitem__)
    pairs = []
    m = len(order)
    for a in range(m):
        ia = order[a]
        xa = xs[ia]
        b = a + 1
        while b < m and xs[order[b]] - xa <= radius:
            ib = order[b]
            i, j = (ia, ib) if ia < ib else (ib, ia)
            if i < n:  # object-object pairs are never tested by the stock loop
                pairs.append((i, j))
            b += 1
    pairs.sort()
    return pairs
