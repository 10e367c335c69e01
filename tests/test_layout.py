"""The package layout: subpackages re-export, the old flat module paths are gone, and every tracked model
loads without them."""

import importlib
import subprocess
import sys
from pathlib import Path

import pytest


def test_road_and_vehicle_packages_keep_the_old_module_names():
    from highway_lc.road import ExitRampGeometry, geometry_from_config
    from highway_lc.road.geometry import ExitRampGeometry as geometry_class
    from highway_lc.vehicle import CHANGE, KEEP, LaneChangeVehicle
    from highway_lc.vehicle.ego import LaneChangeVehicle as ego_class

    assert ExitRampGeometry is geometry_class and callable(geometry_from_config)
    assert LaneChangeVehicle is ego_class and (KEEP, CHANGE) == (0, 1)


def test_subpackages_export_what_they_list():
    for name in ("envs", "road", "vehicle", "policies"):
        package = importlib.import_module(f"highway_lc.{name}")
        assert package.__doc__, name
        for exported in package.__all__:
            assert hasattr(package, exported), f"highway_lc.{name}.{exported}"


def test_registered_entry_points_and_shipped_model_exist():
    import gymnasium as gym

    import highway_lc
    from highway_lc.policies.loading import PRETRAINED_MODEL

    for env_id in highway_lc.ENV_IDS:
        module, _, attr = gym.spec(env_id).entry_point.partition(":")
        assert hasattr(importlib.import_module(module), attr), env_id
    assert PRETRAINED_MODEL.is_file()


def test_old_flat_module_paths_are_gone():
    # The import hook that aliased them (highway_lc/_moved.py) was removed: a model loads without them.
    for old in ("highway_lc.training", "highway_lc.traffic", "highway_lc.env"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(old)


#: The tracked models whose pickles name a module path that no longer exists (or a re-export): the loader
#: replaces their schedules (custom_objects), so it never unpickles those names.
OLD_PATH_MODELS = {
    "results/history_30k/safe_ppo_30k.zip": 30_720,  # highway_lc.training.LinearAnneal
    "results/ablation/ppo_noshield.zip": None,  # highway_lc.training.LinearAnneal
    "results/maskable/maskable_ppo_4k.zip": None,  # highway_lc.experiments.training.LinearAnneal
}


@pytest.mark.parametrize("model, timesteps", [("PRETRAINED_MODEL", 2_002_944), *OLD_PATH_MODELS.items()])
def test_models_load_without_the_old_class_paths(model, timesteps):
    # Loading must not import an old module path (nor warn): -W error turns any DeprecationWarning into a failure.
    path = model if model == "PRETRAINED_MODEL" else repr(str(Path(__file__).parent.parent / model))
    code = (
        "import sys\n"
        "from highway_lc.policies.loading import PRETRAINED_MODEL, load_model\n"
        f"model = load_model({path})\n"
        f"assert {timesteps} is None or model.num_timesteps == {timesteps}, model.num_timesteps\n"
        "assert not [name for name in sys.modules if name.startswith('highway_lc.training')]\n"
    )
    subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c", code], check=True)
