"""Property-based fuzzing (hypothesis) of the config schema and of action sequences.

Random valid configs x random actions: observations finite and in the observation space, rewards and
their components finite, the README's ``info`` keys present, no exception. Random invalid values: a
``ValueError`` naming the key. The fast test covers a few thousand decisions in cheap configs (one
simulation step per decision, light traffic); the slow one >= 10^5 decisions over the whole schema.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from highway_lc import SafetyShield
from highway_lc import config as schema
from highway_lc.envs.action import ACTIONS_COUNT

#: The ``info`` keys the README documents (section "The scenario"), on reset and on every step.
INFO_KEYS = {
    "is_success",
    "crashed",
    "distance_to_exit",
    "lane_change_mode",
    "current_lane",
    "target_lane",
    "completed_changes",
    "completed_aborts",
    "vehicles_count",
    "traffic_collisions",
}
STEP_INFO_KEYS = INFO_KEYS | {"rewards"}
#: Keys drawn by the fuzzer: every number and flag of the scenario (rendering keys do not change a step).
FUZZED = [name for name, key in schema.SCENARIO_KEYS.items() if key.kind != (dict,)]


def _number(key: schema.Key, low: float | None = None, high: float | None = None):
    low = key.low if low is None else max(low, key.low)
    high = key.high if high is None else min(high, key.high)
    if int in key.kind and float not in key.kind:
        return st.integers(int(math.ceil(low)), int(math.floor(high)))
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


@st.composite
def valid_configs(draw, cheap: bool) -> dict:
    """A random valid config: a random subset of keys at random values, the cross-key constraints met by construction.

    :param cheap: keep the scene small (one simulation step per decision, light traffic, short roads)
    """
    keys = schema.SCENARIO_KEYS
    config = {}
    for name in draw(st.lists(st.sampled_from(FUZZED), unique=True, max_size=len(FUZZED))):
        key = keys[name]
        if cheap and name == "fast_simulation":
            continue  # highway-env's own road is many times slower (test_fast_road checks the two agree)
        if key.kind == (bool,):
            config[name] = draw(st.booleans())
        elif key.nullable and draw(st.booleans()):
            config[name] = None
        else:
            config[name] = draw(_number(key, high=_CHEAP_HIGH.get(name) if cheap else None))
    merged = {**schema.default_config(), **config}
    # The cross-key constraints of highway_lc.config._cross_checks, satisfied by redrawing what depends on others.
    lanes = merged["lanes_count"]
    if merged["start_lane_offset"] >= lanes:
        config["start_lane_offset"] = draw(st.integers(1, lanes - 1))
    minimum = 150.0 * config.get("start_lane_offset", merged["start_lane_offset"])
    if merged["distance_to_exit"] < minimum:
        config["distance_to_exit"] = draw(
            st.floats(minimum, max(minimum, _CHEAP_HIGH["distance_to_exit"] if cheap else 5000.0))
        )
    distance = config.get("distance_to_exit", merged["distance_to_exit"])
    if merged["onramp_position"] + merged["onramp_length"] > distance - 50.0:
        config["onramp_length"] = draw(st.floats(40.0, min(500.0, distance - 50.0)))
        config["onramp_position"] = draw(st.floats(0.0, distance - 50.0 - config["onramp_length"]))
    policy_frequency = draw(st.integers(1, 4 if cheap else 10))
    config["policy_frequency"] = policy_frequency
    config["simulation_frequency"] = policy_frequency * (1 if cheap else draw(st.integers(1, 10)))
    schema.validate_config({**schema.default_config(), **config})  # the strategy itself must be right
    return config


#: Upper bounds of the cheap configs (the fast test): the traffic and the road's length cost time.
_CHEAP_HIGH = {
    "traffic_density": 15.0,
    "upstream_flow": 900.0,
    "onramp_flow": 400.0,
    "distance_to_exit": 600.0,
    "upstream_length": 300.0,
    "downstream_length": 300.0,
    "duration": 60.0,
    "cull_distance": 300.0,
}


def _check(env, obs, info, keys: set) -> None:
    assert env.observation_space.contains(obs), obs
    assert np.all(np.isfinite(obs))
    missing = keys - set(info)
    assert not missing, missing
    assert math.isfinite(info["distance_to_exit"])


def run_fuzz_case(config: dict, actions: list[int], seed: int, shield: bool) -> int:
    """Step ``actions`` in the scenario with ``config`` (resetting at an episode's end); returns the decisions made."""
    env = gym.make("highway_lc:exit-lane-change-v0", config=config)
    if shield:
        env = SafetyShield(env)
    obs, info = env.reset(seed=seed)
    _check(env, obs, info, INFO_KEYS)
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        _check(env, obs, info, STEP_INFO_KEYS)
        assert isinstance(reward, float) and math.isfinite(reward), reward
        assert all(math.isfinite(v) for v in info["rewards"].values()), info["rewards"]
        if terminated or truncated:
            seed += 1
            obs, info = env.reset(seed=seed)
    env.close()
    return len(actions)


def _fuzz(cheap: bool, decisions_per_case: int):
    actions = st.lists(st.integers(0, ACTIONS_COUNT - 1), min_size=decisions_per_case, max_size=decisions_per_case)
    return given(config=valid_configs(cheap), actions=actions, seed=st.integers(0, 2**31 - 1), shield=st.booleans())


DECISIONS = {"fast": 0, "slow": 0}


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@_fuzz(cheap=True, decisions_per_case=70)
def test_random_valid_configs_and_actions(config, actions, seed, shield):
    DECISIONS["fast"] += run_fuzz_case(config, actions, seed, shield)


def test_fast_fuzz_covered_thousands_of_decisions():
    # hypothesis may stop early (e.g. a small search space): the fast fuzz must still have run its decisions
    if DECISIONS["fast"] == 0:
        pytest.skip("run with test_random_valid_configs_and_actions")
    assert DECISIONS["fast"] >= 2000


@pytest.mark.slow(
    reason="1,000 hypothesis examples (about 100,000 decisions, many minutes); the fast fuzz test runs fewer"
)
@settings(
    max_examples=1000,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@_fuzz(cheap=False, decisions_per_case=100)
def test_random_valid_configs_and_actions_at_scale(config, actions, seed, shield):
    DECISIONS["slow"] += run_fuzz_case(config, actions, seed, shield)


@pytest.mark.slow(reason="reads the counter of the 1,000-example fuzz run above")
def test_slow_fuzz_covered_a_hundred_thousand_decisions():
    if DECISIONS["slow"] == 0:
        pytest.skip("run with test_random_valid_configs_and_actions_at_scale")
    assert DECISIONS["slow"] >= 100_000


# --- invalid values
def _invalid_values(key: schema.Key):
    """Values ``key`` must refuse: wrong types, and for numbers non-finite and out-of-range ones."""
    wrong = [
        st.text(max_size=5).filter(lambda s: not key.choices or s not in key.choices),
        st.lists(st.integers(), max_size=2),
    ]
    if key.kind == (bool,):
        return st.one_of(*wrong, st.integers(), st.floats())
    if key.kind == (dict,):
        return st.one_of(
            st.dictionaries(
                st.just("type"),
                st.text(max_size=5).filter(lambda s: s not in ("LaneChangeObservation", "LaneChangeAction")),
            )
        )
    if key.kind == (list, tuple):
        return st.one_of(
            st.text(max_size=5),
            st.lists(st.floats(), max_size=4).filter(lambda v: len(v) != 2 or not all(0 <= c <= 1 for c in v)),
        )
    if key.kind == (str,):
        return st.one_of(*wrong[:1], st.integers())
    out = [st.booleans(), *wrong, st.sampled_from([math.inf, -math.inf, math.nan])]
    if key.low is not None:
        out.append(st.floats(max_value=key.low, exclude_max=True, allow_nan=False, allow_infinity=False))
    if key.high is not None:
        out.append(st.floats(min_value=key.high, exclude_min=True, allow_nan=False, allow_infinity=False))
    if int in key.kind and float not in key.kind:
        out.append(st.floats(allow_nan=False).filter(lambda v: not v.is_integer()))
    return st.one_of(*out)


@st.composite
def invalid_entries(draw):
    name = draw(st.sampled_from(sorted(schema.ALL_KEYS)))
    return name, draw(_invalid_values(schema.ALL_KEYS[name]))


@settings(max_examples=600, deadline=None, derandomize=True)
@given(entry=invalid_entries())
def test_random_invalid_values_name_their_key(entry):
    name, value = entry
    with pytest.raises(ValueError, match=f"config key.* '{name}'|config key '{name}'"):
        schema.validate_config({**schema.default_config(), name: value})
