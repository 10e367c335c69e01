"""``BatchSimulator``: N envs of the scenario in one struct-of-arrays state, one compiled call per decision.

Resets build the initial scene with the highway-env backend's own code (``ExitLaneChangeEnv._reset``
on a template env, seeded as that backend is) and copy it into the arrays, so a seed gives the same
scene on both backends; the env's random generator then drives the compiled inflows (Numba's
``Generator`` methods make NumPy's draws), so the random stream goes on as on the highway-env backend.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from numba import typed

from highway_lc.backends.batched import drivers, kernel_cache, scene, shipped, simulation
from highway_lc.backends.batched import shield as batched_shield
from highway_lc.backends.batched.accepts import batched_config, check_actions, check_num_threads
from highway_lc.backends.batched.geometry import lane_table, road_arrays
from highway_lc.backends.batched.state import C_BRAKE, BatchState, parameters
from highway_lc.backends.batched.status import EpisodeStatus
from highway_lc.backends.batched.threads import EnvQueue
from highway_lc.envs.action import ACTIONS_COUNT
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.envs.observation import OBSERVATION_SIZE
from highway_lc.policies.shield import SHIELD_MODES, TrajectoryPredictor, mode_predictor
from highway_lc.road.perturbations import independent_stream
from highway_lc.road.traffic import MIN_SPACING

#: Columns of the reward terms that ``step`` writes after the kernel (see ``simulation.REWARD_KEYS``).
_MISSED_EXIT = simulation.REWARD_KEYS.index("missed_exit")
_SHIELD_PENALTY = simulation.REWARD_KEYS.index("shield_penalty")
#: Vehicle slots per env beyond the initial scene (arrivals; the batch grows when they fill up).
SPARE_SLOTS = 48


class BatchSimulator(EpisodeStatus):
    """The scenario for ``num_envs`` envs at once (no autoreset: see the vector envs for that).

    :param num_envs: number of envs, 1 to :attr:`MAX_NUM_ENVS` (16,384: memory, see there)
    :param config: config overrides (same schema as the other backends)
    :param parallel: spread the envs over threads (:mod:`.threads`; the shield's too); default:
        from 16 envs on
    :param shield: replace catastrophic actions before simulating them, as
        :class:`~highway_lc.policies.shield.SafetyShield` does (:mod:`.shield`: the same predictor, compiled):
        True or ``"model"`` for its default mode, ``"worst-case"`` for that one
    :param shield_penalty: R_p, added to the reward and its safety term when the shield intervenes (<= 0)
    :param num_threads: threads of a parallel batch, 1 to ``NUMBA_NUM_THREADS`` (default: all of them, one
        per core unless ``NUMBA_NUM_THREADS`` says otherwise); results do not depend on it
    :param levels: the traffic drivers' perturbations per env (domain randomisation): stress overrides of
        ``config`` (:data:`.drivers.LEVEL_KEYS`), env ``e`` gets ``levels[e % len(levels)]``; None: ``config``'s
    :param predictor: the shield's predictor, as :class:`~highway_lc.policies.shield.SafetyShield` takes one (its
        parameters, e.g. a :class:`~highway_lc.policies.worst_case.WorstCasePredictor` with other bounds; of
        the ``shield`` mode's class); default: the mode's, with its defaults
    """

    PARALLEL_FROM = 16
    #: Upper bound of ``num_envs``. An env's arrays take about 66 KB at the default config's 129 vehicle
    #: slots (measured: 67.7 MB for 1,024 envs; about 23 KB of it resident after the reset), twice that
    #: after each doubling of the slots in denser traffic: 16,384 envs are about 1.1 GB (2.2 GB doubled).
    MAX_NUM_ENVS = 16384

    def __init__(
        self,
        num_envs: int,
        config: dict | None = None,
        parallel: bool | None = None,
        shield: bool | str = False,
        shield_penalty: float = -1.0,
        num_threads: int | None = None,
        levels: list[dict] | None = None,
        predictor: TrajectoryPredictor | None = None,
    ) -> None:
        self.num_threads = check_num_threads(num_threads)
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if num_envs > self.MAX_NUM_ENVS:
            raise ValueError(
                f"num_envs = {num_envs} is too many: at most {self.MAX_NUM_ENVS} (about 66 KB of arrays per env)"
            )
        if not isinstance(shield_penalty, (int, float, np.integer, np.floating)) or isinstance(shield_penalty, bool):
            raise ValueError(f"shield_penalty must be a number <= 0, got {shield_penalty!r}")
        if shield_penalty > 0:
            raise ValueError(f"shield penalty must be <= 0, got {shield_penalty}")
        if not (isinstance(shield, bool) or shield in SHIELD_MODES):
            raise ValueError(f"shield must be True, False or one of {', '.join(SHIELD_MODES)}, got {shield!r}")
        self.shield = bool(shield)
        self.shield_mode = shield if isinstance(shield, str) else "model"
        if predictor is not None and not self.shield:
            raise ValueError("a predictor is the shield's: it needs shield=True or a shield mode")
        predictor = mode_predictor(self.shield_mode, predictor)  # checked before anything is built
        self.shield_penalty = float(shield_penalty)
        self.num_envs = int(num_envs)
        self.parallel = self.num_envs >= self.PARALLEL_FROM if parallel is None else bool(parallel)
        self._kernels = f"{'parallel' if self.parallel else 'serial'}-{'shield' if self.shield else 'plain'}"
        self.env_queue = EnvQueue(self.num_threads if self.parallel else 1)
        shipped.install(self._kernels)  # a fresh cache: the shipped portable kernels, if any, instead of a compile
        kernel_cache.announce_cold_compile(self._kernels)  # else the first reset and decision compile them
        self.config = batched_config(config)
        self.env_configs = drivers.level_configs(self.config, levels, self.num_envs)
        for env_config in self.env_configs:
            batched_config(env_config)  # (a level's values, checked as the batch's)
        self.driver_params = drivers.level_parameters(self.env_configs)
        self._driver_draws = drivers.draws(self.driver_params)
        self.template = ExitLaneChangeEnv(config=dict(self.config))
        self.template.reset(seed=0)
        network = self.template.road.network
        self.geometry = self.template.geometry
        self.table = lane_table(network)
        self.road = road_arrays(self.table, self.geometry)
        onramp_x0 = float(network.get_lane(self.geometry.onramp_entry).position(0.0, 0.0)[0])
        self.cfg, self.ids = parameters(self.config, self.geometry, self.table, onramp_x0)
        self.weights = simulation.reward_weights(self.config)
        traffic = self.template.traffic
        self.source_names = list(traffic.sources)
        self.rates = np.array([rate for _, rate in traffic.sources.values()], dtype=np.float64)
        self.frames = int(self.config["simulation_frequency"] // self.config["policy_frequency"])
        obstacle = self.template.road.objects[0].position
        self.scene = scene.scene_parameters(self.config, self.geometry, (float(obstacle[0]), float(obstacle[1])))
        ramp = self.geometry.ramp_lane
        self.ramp_chain = np.array(
            [self.table.flat(i) for i in (("a", "b1", ramp), ("b1", "b", ramp), ("b", "c", ramp))], dtype=np.int64
        )
        self.spacing_buffer = np.zeros(int((self.geometry.x_end - self.geometry.x_start) / MIN_SPACING) + 8)
        self.scales = self.template.observation_type.scales()
        self.state = BatchState(
            self.num_envs,
            len(self.template.road.vehicles) + 1 + SPARE_SLOTS,
            len(self.source_names),
            int(self.driver_params[:, drivers.D_DELAY].max()) + 1,
        )
        self.state.driver_params[:] = self.driver_params
        self._scratch()
        self.rngs = typed.List([np.random.default_rng(0) for _ in range(self.num_envs)])
        # The drivers' perturbations' generators (only drawn from at a level that draws).
        self.driver_rngs = typed.List([np.random.default_rng(0) for _ in range(self.num_envs)])
        self._seeded = np.zeros(self.num_envs, dtype=bool)
        self.episode = np.zeros((self.num_envs, simulation.EPISODE_SIZE))
        self.obs_si = np.zeros((self.num_envs, OBSERVATION_SIZE))
        self.obs = np.zeros((self.num_envs, OBSERVATION_SIZE), dtype=np.float64)
        self.rewards = np.zeros((self.num_envs, len(simulation.REWARD_KEYS)))
        self.last_actions = np.zeros(self.num_envs, dtype=np.int64)
        # The info's executed and proposed actions of each env's last decision (-1: none since its reset).
        self.info_actions = np.full(self.num_envs, -1, dtype=np.int64)
        self.info_proposed = np.full(self.num_envs, -1, dtype=np.int64)
        # The shield: its predictor's parameters, the scores of the current scenes (``_stale``: to redo),
        # and the last decision's proposed actions (``last_actions`` are the executed ones).
        g = self.geometry
        self.predictor_params = batched_shield.predictor_parameters(
            predictor, g.lane_center(g.ramp_lane) + g.lane_width, float(self.config["max_heading"])
        )
        self.scores = np.zeros((self.num_envs, ACTIONS_COUNT))
        self._stale = np.ones(self.num_envs, dtype=np.bool_)
        self.proposed_actions = np.zeros(self.num_envs, dtype=np.int64)
        self._ego_scratch = (
            np.zeros(self.num_envs, dtype=np.int64),
            np.zeros((self.num_envs, 8)),
            np.zeros(self.num_envs, dtype=np.int64),
        )

    def _scratch(self) -> None:
        shape = (self.num_envs, self.state.capacity)
        lanes = len(self.table.indexes)
        # x-sorted items and their positions in that order; each item's lanes with its coordinate on them;
        # the sorted count; a flag per slot; collision hits (pair, flags, translation); polygon corners;
        # each item's heading cosine and sine while the vehicles act.
        self.scratch = (
            np.zeros(shape, dtype=np.int64),
            np.zeros(shape, dtype=np.int64),
            np.zeros((*shape, lanes)),
            np.zeros((*shape, lanes), dtype=np.bool_),
            np.zeros(self.num_envs, dtype=np.int64),
            np.zeros(shape, dtype=np.bool_),
            np.zeros((self.num_envs, 64, 4)),
            np.zeros((self.num_envs, 2, 5, 2)),
            np.zeros(shape),
            np.zeros(shape),
        )
        # The shield's traffic buffer, selected slots, per-action keys and each env's hardest traffic braking
        # (see :mod:`.shield`).
        self.shield_buffers = (
            np.zeros((*shape, batched_shield.F_SIZE)),
            np.zeros(shape, dtype=np.int64),
            np.zeros((self.num_envs, ACTIONS_COUNT, batched_shield.K_SIZE)),
            drivers.hardest_braking(self.driver_params, float(self.cfg[C_BRAKE])),
        )

    def _grow(self) -> None:
        """Double the vehicle slots of every env (keeps the state)."""
        old, cap = self.state, self.state.capacity
        new = BatchState(self.num_envs, 2 * cap, old.sources, old.delay_capacity)
        slot_fields = BatchState.FLOAT_FIELDS + BatchState.INT_FIELDS + BatchState.BOOL_FIELDS + ("order", "commands")
        for name, value in vars(old).items():
            if name in slot_fields:
                getattr(new, name)[:, :cap] = value
            elif isinstance(value, np.ndarray):
                setattr(new, name, value.copy())
        self.state = new
        self._scratch()

    # --- episodes
    def reset_envs(self, envs, seeds=None) -> None:
        """Start a new episode in each of ``envs`` (a seed each, or None to continue its random stream).

        The scene is the compiled copy of ``ExitLaneChangeEnv._reset`` (:mod:`.scene`), with the
        generator gymnasium gives a seeded env.

        :param envs: env numbers
        :param seeds: one seed (int or None) per env, or None
        """
        envs = [int(e) for e in envs]
        seeds = [None] * len(envs) if seeds is None else list(seeds)
        if len(seeds) != len(envs):
            raise ValueError(f"got {len(seeds)} seeds for {len(envs)} envs")
        s = self.state
        for e, seed in zip(envs, seeds, strict=True):
            if seed is not None:
                self.rngs[e] = seeding.np_random(int(seed))[0]
            elif not self._seeded[e]:
                self.rngs[e] = np.random.default_rng()
            self._seeded[e] = True
            rng = self.rngs[e]
            if self._driver_draws[e]:  # as TrafficPerturbations at the highway-env backend's reset
                self.driver_rngs[e] = independent_stream(rng)
            before = rng.bit_generator.state
            while True:
                s = self.state
                s.clear_env(e)
                s.origin_lane[e] = int(self.scene[scene.S_EGO_LANE])
                s.plan[e] = 0.0
                s.plan[e, 2] = s.origin_lane[e] * self.geometry.lane_width
                for name in (
                    "clock",
                    "mode",
                    "longitudinal_command",
                    "lateral_acceleration",
                    "lateral_jerk",
                    "longitudinal_acceleration",
                    "longitudinal_jerk",
                    "completed_changes",
                    "completed_aborts",
                ):
                    getattr(s, name)[e] = 0
                if scene.populate(
                    self.cfg,
                    self.scene,
                    self.road,
                    self.geometry.lanes_count,
                    self.ramp_chain,
                    s.vehicles(),
                    rng,
                    e,
                    self.spacing_buffer,
                ):
                    break
                rng.bit_generator.state = before  # redo the draws in a bigger batch
                self._grow()
            s.ego_slot[e] = s.order[e, s.count[e] - 1]
            drivers.configure_scene(self.cfg, s.vehicles(), s.drivers(), self.driver_rngs[e], e)
            self._new_scene(e)
        self._observe(envs)

    def _new_scene(self, e: int) -> None:
        """Env ``e`` holds a new scene: its shield scores are stale, no previous x order, a new episode."""
        self._stale[e] = True
        self.scratch[4][e] = 0
        self.episode[e] = 0.0
        self.rewards[e] = 0.0  # a reset's info has no reward terms
        self.info_actions[e] = self.info_proposed[e] = -1

    def _observe(self, envs) -> None:
        """Observations (raw and normalised) of the envs ``envs`` into ``obs_si`` / ``obs``."""
        simulation.observe_all(
            self.cfg,
            self.ids,
            self.state.vehicles(),
            self.state.ego(),
            self.scales,
            np.array(envs, dtype=np.int64),
            self.obs_si,
            self.obs,
        )

    def reset_envs_from_highway_env(self, envs, seeds) -> None:
        """:meth:`reset_envs` through the highway-env backend's own reset (slow; the scene's reference).

        :param envs: env numbers
        :param seeds: one seed per env
        """
        template = self.template
        for e, seed in zip(envs, seeds, strict=True):
            template.reset(seed=int(seed))
            self.load_scene(int(e), template)

    def load_scene(self, e: int, env) -> None:
        """Copy the current scene of a highway-env backend env (e.g. a hand-built one) into env ``e``.

        The env's random generator is copied too (same state, separate object), so both go on with the
        same draws.

        :param e: env number
        :param env: an ``ExitLaneChangeEnv`` with the same config as this batch
        """
        env = env.unwrapped
        while len(env.road.vehicles) + 1 + 4 > self.state.capacity:
            self._grow()
        self.state.load_env(e, env, self.table)
        self._new_scene(e)
        rng = np.random.default_rng()
        rng.bit_generator.state = env.np_random.bit_generator.state
        self.rngs[e] = rng
        perturbations = env.traffic.perturbations.rng
        if perturbations is not None:
            copied = np.random.default_rng()
            copied.bit_generator.state = perturbations.bit_generator.state
            self.driver_rngs[e] = copied
        self._seeded[e] = True
        self.episode[e, simulation.E_TIME] = env.time
        self.episode[e, simulation.E_REACHED] = float(env._reached_target)
        self._observe([e])

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> None:
        """One decision of every active env (results in ``obs``, ``rewards``, ``terminated()`` ...).

        :param actions: one action in 0..5 per env
        :param active: envs to step (default: all)
        :raises ValueError: a bad action array
        """
        actions = check_actions(actions, self.num_envs)
        active = np.ones(self.num_envs, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        # At most one arrival per source and step enters: room for one decision's arrivals.
        while int(self.state.count.max()) + 1 + self.frames * len(self.source_names) > self.state.capacity:
            self._grow()
        self.last_actions = actions.astype(np.int64)
        if self.shield:  # (the active envs' actions replaced in place by decide, each before its decision)
            self.proposed_actions = self.last_actions.copy()
        self.env_queue.run(
            simulation.decide,
            (
                self.cfg,
                self.weights,
                self.road,
                self.ids,
                self.state.vehicles(),
                self.state.ego(),
                self.state.traffic(),
                self.rates,
                self.rngs,
                self.state.drivers(),
                self.driver_rngs,
                self.scratch,
                self.episode,
                self.scales,
                self.last_actions,
                active,
                self.frames,
                self.obs_si,
                self.obs,
                self.rewards,
                self._shield_args() if self.shield else None,
            ),
        )
        if self.config["missed_exit_reward"]:
            # On the efficiency term and as its own term, as reward.reward_components has it.
            missed = active & self.missed_exit()
            self.rewards[missed, 1] += self.config["missed_exit_reward"]
            self.rewards[missed, _MISSED_EXIT] = self.config["missed_exit_reward"]
        if self.shield:
            # R_p on the reward's safety term and as its own term (SafetyShield's info["rewards"]).
            penalty = np.where(self.last_actions != self.proposed_actions, self.shield_penalty, 0.0)
            self.rewards[active, 2] += penalty[active]
            self.rewards[active, _SHIELD_PENALTY] = penalty[active]
        self._stale |= active
        self.info_actions[active] = self.last_actions[active]
        self.info_proposed[active] = (self.proposed_actions if self.shield else self.last_actions)[active]
        if self._kernels:
            kernel_cache.mark_warm(self._kernels)
            self._kernels = ""

    # --- the shield
    def _shield_args(self) -> tuple:
        """The shield's state as ``shield_env`` takes it: predictor parameters, the ego's scratch copy (the plans it
        predicts), buffers, the scores and which of them are stale."""
        ego = self.state.ego()
        mode, plan, longitudinal = self._ego_scratch
        ego_scratch = (ego[0], ego[1], mode, ego[3], plan, longitudinal, *ego[6:])
        return self.predictor_params, ego_scratch, self.shield_buffers, self.scores, self._stale

    def _run_shield(self, actions: np.ndarray) -> None:
        """Scores of the stale envs; each ``actions[e] >= 0`` replaced in place by the shield's choice."""
        params, ego_scratch, buffers, scores, stale = self._shield_args()
        args = (self.cfg, self.road, self.ids, params, self.state.vehicles(), self.state.ego(), ego_scratch, buffers)
        self.env_queue.run(batched_shield.shield_all, (*args, scores, stale, actions))

    def shield_scores(self) -> np.ndarray:
        """``TrajectoryPredictor.clearances`` of every env's current scene, shape (num_envs, 6) (a copy)."""
        if self._stale.any():
            self._run_shield(np.full(self.num_envs, -1, dtype=np.int64))
        return self.scores.copy()

    def replacements(self, actions: np.ndarray) -> np.ndarray:
        """The actions the shield would execute instead of ``actions`` in the current scenes
        (``SafetyShield.replacement``; needs ``shield=True``).

        :param actions: one proposed action in 0..5 per env
        """
        if not self.shield:
            raise RuntimeError("replacements() needs a BatchSimulator with shield=True")
        executed = check_actions(actions, self.num_envs).astype(np.int64)
        self._run_shield(executed)
        return executed

    def action_masks(self) -> np.ndarray:
        """``SafetyShield.action_masks`` of every env, shape (num_envs, 6): the safe actions, or the least
        catastrophic one if none is safe."""
        scores = self.shield_scores()
        masks = scores >= 0.0
        none = ~masks.any(axis=1)
        masks[none, np.argmax(scores[none], axis=1)] = True
        return masks
