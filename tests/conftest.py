"""Shared fixtures: the scenario, and an empty road for hand-built scenes."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym
import pytest
import yaml

import highway_lc  # noqa: F401

#: Config of a road with no traffic and no inflow, for hand-built scenes.
EMPTY_ROAD = {"traffic_density": 1.0, "upstream_flow": 0.0, "onramp_flow": 0.0}


def make_empty_env(**overrides):
    """The scenario with every traffic vehicle removed and no inflow; returns the unwrapped env."""
    env = gym.make("highway_lc:exit-lane-change-v0", config={**EMPTY_ROAD, **overrides}).unwrapped
    env.reset(seed=0)
    env.clear_traffic()
    env.vehicle.observe_surroundings()
    return env


@pytest.fixture
def empty_env():
    env = make_empty_env()
    yield env
    env.close()


@pytest.fixture
def light_env():
    env = gym.make("highway_lc:exit-lane-change-light-v0")
    yield env
    env.close()


@pytest.fixture
def short_config(tmp_path):
    """A ``--config`` file of 10 s episodes of the default traffic (dense, short runs)."""
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump({"env": {"duration": 10.0}}))
    return str(path)


@pytest.hookimpl(tryfirst=True)  # before -m deselects them: every slow test is checked, whatever the run selects
def pytest_collection_modifyitems(config, items):
    """Every slow test states why it is not in the default suite: ``@pytest.mark.slow(reason="...")``.

    CI runs the default suite and ``tests/test_docs.py``'s slow checks (``.ci/run``); the other slow tests run by
    ``bash scripts/test.sh -m slow``. The reason (what the test costs, what it covers beyond the fast ones) is
    what tells a reader whether skipping it in CI is safe, so a slow marker without one fails the collection.
    """
    missing = sorted(
        {
            item.nodeid.split("[")[0]
            for item in items
            for mark in item.iter_markers("slow")
            if not mark.kwargs.get("reason")
        }
    )
    if missing:
        raise pytest.UsageError("slow tests without @pytest.mark.slow(reason=...): " + ", ".join(missing))
