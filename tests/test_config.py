"""Config validation: bad keys and values fail early, naming the key and the allowed range."""

import gymnasium as gym
import pytest

from highway_lc.config import ALL_KEYS, config_table_markdown, default_config, validate_config

ENV_ID = "highway_lc:exit-lane-change-v0"


@pytest.mark.parametrize(
    "override, message",
    [
        ({"trafic_density": 20}, "unknown config key 'trafic_density'; did you mean 'traffic_density'"),
        ({"traffic_density": -5}, r"'traffic_density' = -5 is out of range; allowed: \[1, 80\]"),
        ({"traffic_density": "dense"}, "'traffic_density' must be of type int/float"),
        ({"lanes_count": 1}, r"'lanes_count' = 1 is out of range; allowed: \[2, 6\]"),
        ({"lanes_count": 2.5}, "'lanes_count' must be of type int"),
        ({"lanes_count": True}, "'lanes_count' must be"),
        ({"start_lane_offset": 3}, r"'start_lane_offset' = 3 must be < lanes_count = 3; allowed: \[1, 2\]"),
        ({"distance_to_exit": 200.0, "start_lane_offset": 2}, "'distance_to_exit' = 200.0 m is too short"),
        ({"distance_to_exit": 100.0}, r"'distance_to_exit' = 100.0 is out of range"),
        ({"fast_simulation": "yes"}, "'fast_simulation' must be of type bool"),
        ({"duration": float("nan")}, "'duration' = nan is not a finite number"),
        ({"policy_frequency": 3}, "'policy_frequency' must divide 'simulation_frequency'"),
        ({"observation": {"type": "Kinematics"}}, "'observation' is fixed"),
    ],
)
def test_bad_config_fails_at_make(override, message):
    with pytest.raises(ValueError, match=message):
        gym.make(ENV_ID, config=override)


def test_bad_config_fails_at_configure():
    env = gym.make(ENV_ID, config={"traffic_density": 5.0})
    with pytest.raises(ValueError, match="'lane_width' = 10 is out of range"):
        env.unwrapped.configure({"lane_width": 10})
    with pytest.raises(ValueError, match="unknown config key 'speed'"):
        env.reset(options={"config": {"speed": 3}})
    # A failed configure leaves the configuration unchanged.
    assert env.unwrapped.config["lane_width"] == 3.75


def test_valid_overrides_take_effect_at_reset():
    env = gym.make(ENV_ID, config={"traffic_density": 5.0})
    env.unwrapped.configure({"lanes_count": 4, "start_lane_offset": 2})
    env.reset(seed=0)
    assert env.unwrapped.geometry.lanes_count == 4
    assert env.unwrapped.vehicle.origin_lane == 1


def test_defaults_are_valid_and_documented():
    config = default_config()
    validate_config(config)
    assert config["lane_width"] == 3.75 and config["distance_to_exit"] == 800.0
    assert config["traffic_density"] >= 25.0
    assert config["max_acceleration"] == 2.5 and config["max_braking"] == 4.5
    table = config_table_markdown()
    for name, key in ALL_KEYS.items():
        assert f"`{name}`" in table and key.doc and key.unit


def test_backend_keys_come_from_the_backend_env_class():
    from highway_lc.backends.sumo.env import SumoExitLaneChangeEnv
    from highway_lc.envs.backend_config import backend_keys, validate_overrides

    assert backend_keys("highway-env") == {}
    assert backend_keys("sumo") == SumoExitLaneChangeEnv.EXTRA_CONFIG_KEYS
    assert validate_overrides({"sumo_lateral_resolution": 0.5}, "sumo") == {"sumo_lateral_resolution": 0.5}
    with pytest.raises(ValueError, match="unknown config key 'sumo_lateral_resolution'"):
        validate_overrides({"sumo_lateral_resolution": 0.5})
    with pytest.raises(ValueError, match="unknown backend 'carla'"):
        validate_overrides({}, "carla")


def test_command_line_configs_are_validated_by_the_schema_without_building_an_env(tmp_path, monkeypatch):
    from highway_lc import cli
    from highway_lc.envs.env import ExitLaneChangeEnv

    def no_env(*args, **kwargs):
        raise AssertionError("validation built an env")

    monkeypatch.setattr(ExitLaneChangeEnv, "__init__", no_env)
    good, bad = tmp_path / "good.yaml", tmp_path / "bad.yaml"
    good.write_text("traffic_density: 10\n")
    bad.write_text("traffic_density: -5\n")
    assert cli._validated_config(str(good)) == {"traffic_density": 10}
    with pytest.raises(cli.CliError, match="'traffic_density' = -5 is out of range"):
        cli._validated_config(str(bad))


def test_one_message_format_for_env_and_training_keys():
    from highway_lc.config import Key, check_value

    key = Key(1, int, low=0, high=5)
    for what in ("config", "training config"):
        with pytest.raises(ValueError, match=f"^{what} key 'n' = 9 is out of range; allowed: \\[0, 5\\]$"):
            check_value("n", key, 9, what)
        with pytest.raises(ValueError, match=f"^{what} key 'n' must be of type int \\(an integer\\), got str 'x'$"):
            check_value("n", key, "x", what)
