"""The worst-case predictor of the safety shield (``SafetyShield(env, mode="worst-case")``): an action is safe
only if it is safe against *every* behaviour of the nearby vehicles within stated bounds, an RSS-style
check of reachable sets (Shalev-Shwartz et al., 2017) along the model predictor's nominal plan.

**Bounds** (the traffic's own limits, :class:`~highway_lc.road.traffic.TrafficVehicle`):

- longitudinal acceleration anywhere in ``[-b_max, a_max]`` (each vehicle's ``COMFORT_ACC_MIN`` and
  ``COMFORT_ACC_MAX``: -4.5 and 2.5 m/s^2 by default), speed in ``[0, speed_limit]`` (or its current
  speed, if higher); a driver that brake-checks (:mod:`highway_lc.road.perturbations`) brakes up to its
  check's ``brake_check_decel`` instead, when that is harder (:func:`hardest_braking`);
- a vehicle behind the ego reacts to it once the ego overlaps its lateral extent, after a reaction
  delay of at most ``reaction_delay`` (0.6 s) during which it may still accelerate at ``a_max``, and then
  brakes at least ``follower_braking`` (default: its ``b_max``);
- lateral: a vehicle that is changing lanes (its target lane is not its lane, or it moves laterally
  faster than ``lateral_speed`` m/s) may be anywhere between its lane and its target lane, for the whole
  horizon; a vehicle that keeps its lane stays in it. A lane change a lane-keeping neighbour *might
  start* within the horizon is not assumed (traffic has no indicators; assuming one beside every gap
  would refuse nearly every change in dense traffic), so it is not covered.

**Check** (for each action, along the ego's nominal prediction of the model predictor, and on top of the
model predictor's own check: the score is the smaller of the two). With ``d_RSS(v_r, v_f, rho, a, b_r,
b_f) = max(0, v_r rho + a rho^2 / 2 + (v_r + a rho)^2 / (2 b_r) - v_f^2 / (2 b_f))``, the distance a rear
vehicle needs to stop behind a front one braking ``b_f`` if it reacts after ``rho`` at acceleration ``a``
and then brakes ``b_r``:

- for a neighbour whose lateral occupancy the ego's footprint starts to overlap during the plan (it
  enters the lane of one, or one's change reaches it), at time ``t``: one *ahead* of the ego now must be
  far enough *now* for the ego to stop behind it if it brakes hardest from now (its worst case: braking
  at its :func:`hardest_braking` at once), the ego braking too after ``ego_response``: bumper gap >
  ``margin + d_RSS(ego, it, ego_response, ego a_max, ego b_max, its hardest braking)`` (the ego may brake
  during its change, so it need not wait for ``t``); one *behind* the ego at ``t`` is taken at its most
  forward reachable state then (``a_max`` since now, up to the speed limit: the traffic's IDM does not
  react to the ego before it overlaps its lane), and the gap must exceed ``margin + d_RSS(it, ego,
  reaction_delay, a_max, follower_braking, ego b_max)``; a neighbour level with the ego has a negative gap: unsafe;
- at every step where the ego overlaps a neighbour ahead: the gap must exceed ``margin + d_RSS`` of its
  predicted state, so that the ego can still brake behind it if it starts braking hardest then (the plan's
  *safe exit*, at the horizon's end included).

**Guarantee**, within the bounds, with the ego following its nominal prediction until the end of the
horizon and braking (at up to its ``max_braking``, after ``ego_response``) behind a vehicle ahead: no
neighbour whose overlap starts during the plan can hit the ego without breaking a bound or its duty to
react, and the ego does not run into one ahead. **Not guaranteed**: vehicles already overlapping the ego
when the decision is taken (a follower already behind it is responsible for its distance; the model check
still covers it), lane changes not yet under way, vehicles beyond ``window``, behaviour outside the bounds
(e.g. a SUMO driver's own braking limits, a reaction delay above ``reaction_delay``), and the ego's own IDM,
which brakes smoothly rather than as RSS's proper response. It is a filter on the prediction, not a proof over the
simulator.
"""

from __future__ import annotations

import numpy as np

from highway_lc.policies.prediction import LENGTH, WIDTH, TrajectoryPredictor, box_half_extents

#: Reaction delay of a neighbour behind the ego [s]: RSS's response time of a human driver is 0.5-1 s;
#: the traffic's IDM reacts within one simulation step, so 0.6 s is a margin above it, not its value.
REACTION_DELAY = 0.6
#: Response time of the ego to a vehicle ahead braking [s]: its IDM acts every simulation step (0.1 s at
#: 10 Hz); two steps cover the one that sees the braking and the one that applies it.
EGO_RESPONSE = 0.2
#: Lateral speed above which a neighbour counts as changing lanes [m/s] (lane keeping stays below 0.2).
LATERAL_SPEED = 0.3
#: The checks of an action's score (:meth:`WorstCasePredictor.check_scores`): the model predictor's, the safe
#: exit behind a leader it overlaps, a leader ahead now that it starts to overlap, a follower it starts to overlap.
CHECKS = ("model", "safe_exit", "leader_now", "follower")


def rss_distance(v_rear, v_front, response, acceleration, braking_rear, braking_front):
    """RSS's safe longitudinal distance (bumper to bumper) of a rear vehicle behind a front one; works on arrays
    and on floats (the batched shield compiles it).

    :param v_rear: the rear vehicle's speed [m/s]
    :param v_front: the front vehicle's speed [m/s]
    :param response: the rear vehicle's response time [s]
    :param acceleration: its acceleration during the response time [m/s^2]
    :param braking_rear: its braking after it [m/s^2], > 0
    :param braking_front: the front vehicle's hardest braking [m/s^2], > 0
    """
    v_reacted = v_rear + acceleration * response
    d = v_rear * response + 0.5 * acceleration * response**2 + v_reacted**2 / (2 * braking_rear)
    return np.maximum(d - v_front**2 / (2 * braking_front), 0.0)


def hardest_braking(vehicle) -> float:
    """The hardest braking ``vehicle`` can do [m/s^2, > 0]: its IDM's limit, or its brake checks' if harder.

    A brake check overrides the IDM's command (``min(IDM, -brake_check_decel)``), past the IDM's clip: a
    bound of the comfort limit alone is broken by every check deeper than it (6 against 4.5 m/s^2 in the
    stress suite), and RSS's distance to a leader depends on the leader's hardest braking.
    """
    braking = -float(getattr(vehicle, "COMFORT_ACC_MIN", -4.5))
    perturbation = getattr(vehicle, "perturbation", None)
    if perturbation is not None and perturbation.brake_check_probability > 0.0:
        braking = max(braking, float(perturbation.brake_check_decel))
    return braking


def accelerating_from_now(x0, v0, acceleration, v_cap, t):
    """Position and speed at times ``t`` (rows) of vehicles (columns) accelerating at ``acceleration`` up to
    ``v_cap``; on floats too (the batched shield compiles it)."""
    reach = np.maximum(v_cap - v0, 0.0) / acceleration
    tt = np.minimum(t, reach)
    x = x0 + v0 * tt + 0.5 * acceleration * tt**2 + np.maximum(v0 + acceleration * tt, 0.0) * (t - tt)
    return x, np.minimum(v0 + acceleration * t, np.maximum(v_cap, v0))


class WorstCasePredictor(TrajectoryPredictor):
    """The model predictor's score, lowered to the worst case over the bounds of the module docstring.

    :param reaction_delay: a follower's reaction delay [s]
    :param ego_response: the ego's response time to a braking leader [s]
    :param follower_braking: a follower's braking after its delay [m/s^2] (default: its own ``b_max``)
    :param lateral_speed: lateral speed above which a neighbour counts as changing lanes [m/s]
    :param kwargs: :class:`~highway_lc.policies.prediction.TrajectoryPredictor`'s parameters
    """

    def __init__(
        self,
        reaction_delay: float = REACTION_DELAY,
        ego_response: float = EGO_RESPONSE,
        follower_braking: float | None = None,
        lateral_speed: float = LATERAL_SPEED,
        **kwargs,
    ):
        super().__init__(**kwargs)
        if reaction_delay < 0 or ego_response < 0 or (follower_braking is not None and follower_braking <= 0):
            raise ValueError("reaction_delay and ego_response must be >= 0, follower_braking > 0")
        self.reaction_delay, self.ego_response = float(reaction_delay), float(ego_response)
        self.follower_braking, self.lateral_speed = follower_braking, float(lateral_speed)
        self._speed_cap, self._max_heading = np.inf, 0.3
        self._hardest = np.empty(0)  # each predicted vehicle's hardest braking, set with the traffic state
        self._checks: dict[tuple, dict[str, float]] = {}  # each rollout's score per check, by rollout key

    def clearances(self, env) -> np.ndarray:
        """Score of each action: the smaller of the model's and of the worst case's (negative: catastrophic)."""
        self._speed_cap = float(env.config["speed_limit"])
        self._max_heading = float(env.config["max_heading"])
        self._checks = {}
        return super().clearances(env)

    def check_scores(self, env) -> dict[str, np.ndarray]:
        """Each action's score per check of :data:`CHECKS` (inf: the check does not apply); an action's
        :meth:`clearances` score is the smallest of its row, so a negative entry names what refuses it."""
        self.clearances(env)
        rows = [self._checks[key] for key in self._action_keys]
        return {check: np.array([row[check] for row in rows]) for check in CHECKS}

    def _traffic_state(self, env):
        state = super()._traffic_state(env)
        # Aligned with the state's vehicles; a leader's worst case, not the IDM's b of the model rollout.
        self._hardest = np.array([hardest_braking(v) for v in state[0]], dtype=float)
        return state

    def _rollout(self, ego, plan, chosen, state, lane_width: float, record: list | None = None) -> float:
        steps: list = []
        nominal = super()._rollout(ego, plan, chosen, state, lane_width, record=steps)
        if record is not None:
            record.extend(steps)
        others, x0, y0, v0, vy0, y_goal, _, a_max, b_max = state
        checks = dict.fromkeys(CHECKS, np.inf)
        checks["model"] = nominal
        if len(others):
            checks.update(self._worst_case(ego, steps, x0, y0, v0, vy0, y_goal, a_max, b_max))
        self._checks[(plan, chosen)] = checks
        return min(checks.values())

    def _worst_case(self, ego, steps: list, x0, y0, v0, vy0, y_goal, a_max, b_max) -> dict[str, float]:
        ex = np.array([s[0] for s in steps])[:, None]
        ey = np.array([float(ego.position[1])] + [s[1] for s in steps])
        ev = np.array([s[2] for s in steps])[:, None]
        eheading = np.array([float(ego.heading)] + [s[3] for s in steps])
        x_nominal, v_nominal = np.array([s[4] for s in steps]), np.array([s[5] for s in steps])
        t = self.dt * np.arange(1, len(steps) + 1)[:, None]
        # Lateral occupancy: a changing vehicle anywhere between its lane and its target lane, its box at
        # the heading bound; a lane keeper its own footprint.
        changing = (np.abs(vy0) > self.lateral_speed) | (np.abs(y_goal - y0) > 0.5)
        _, hy_changing = box_half_extents(self._max_heading)
        half_width = np.where(changing, hy_changing, WIDTH / 2)
        low = np.where(changing, np.minimum(y0, y_goal), y0) - half_width
        high = np.where(changing, np.maximum(y0, y_goal), y0) + half_width
        ego_hx, ego_hy = box_half_extents(eheading)
        overlap = (ey[:, None] + ego_hy[:, None] + self.lateral_margin > low) & (
            ey[:, None] - ego_hy[:, None] - self.lateral_margin < high
        )
        onset = overlap[1:] & ~overlap[:-1]  # rows: steps 1..N; the overlap began during the plan
        overlap, ego_hx = overlap[1:], ego_hx[1:, None]
        half_lengths = ego_hx + LENGTH / 2
        a_ego, b_ego = float(ego.max_acceleration), float(ego.max_braking)
        ahead = x_nominal > ex
        scores = dict.fromkeys(CHECKS[1:], np.inf)
        # The safe exit: behind every vehicle ahead it overlaps, the ego can stop if that one brakes hardest now.
        gap = x_nominal - ex - half_lengths
        need = self.margin + rss_distance(ev, v_nominal, self.ego_response, a_ego, b_ego, self._hardest)
        mask = overlap & ahead
        if mask.any():
            scores["safe_exit"] = float(np.min((gap - need)[mask]))
        # Onsets: a vehicle ahead now must be far enough for the ego to stop behind it if both brake hardest
        # from now (the ego may brake during its change: RSS's distance at the decision)...
        mask = onset & (x0 > float(ego.position[0]))
        if mask.any():
            gap0 = x0 - float(ego.position[0]) - float(box_half_extents(ego.heading)[0]) - LENGTH / 2
            need0 = self.margin + rss_distance(float(ego.speed), v0, self.ego_response, a_ego, b_ego, self._hardest)
            scores["leader_now"] = float(np.min(np.broadcast_to(gap0 - need0, mask.shape)[mask]))
        # ...and a vehicle behind at its most forward reachable state (a_max since now: it has no reason to
        # react before), then reacting after its delay.
        mask = onset & ~ahead
        if mask.any():
            x_high, v_high = accelerating_from_now(x0, v0, a_max, max(self._speed_cap, 0.0), t)
            braking = b_max if self.follower_braking is None else self.follower_braking
            gap = ex - x_high - half_lengths
            need = self.margin + rss_distance(v_high, ev, self.reaction_delay, a_max, braking, b_ego)
            scores["follower"] = float(np.min((gap - need)[mask]))
        return scores
