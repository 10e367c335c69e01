"""The package layout: old flat module paths still import (deprecated), subpackages re-export."""

import importlib
import subprocess
import sys
from pathlib import Path

import pytest


def test_old_module_paths_are_the_moved_modules_with_a_warning():
    # A fresh interpreter: in this one an alias may already be in sys.modules (warned once, then cached).
    code = (
        "import importlib, warnings\n"
        "from highway_lc._moved import MOVED_MODULES\n"
        "for old, new in MOVED_MODULES.items():\n"
        "    with warnings.catch_warnings(record=True) as caught:\n"
        "        warnings.simplefilter('always')\n"
        "        module = importlib.import_module(old)\n"
        "    assert module is importlib.import_module(new), old\n"
        "    assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught), old\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_old_class_paths_resolve_to_the_same_classes():
    from highway_env import utils

    from highway_lc.road.traffic import TrafficVehicle

    with pytest.warns(DeprecationWarning):
        importlib.import_module("highway_lc.traffic")
    assert utils.class_from_path("highway_lc.traffic.TrafficVehicle") is TrafficVehicle


def test_road_and_vehicle_packages_keep_the_old_module_names():
    from highway_lc.road import ExitRampGeometry, geometry_from_config
    from highway_lc.road.geometry import ExitRampGeometry as geometry_class
    from highway_lc.vehicle import CHANGE, KEEP, LaneChangeVehicle
    from highway_lc.vehicle.ego import LaneChangeVehicle as ego_class

    assert ExitRampGeometry is geometry_class and callable(geometry_from_config)
    assert LaneChangeVehicle is ego_class and (KEEP, CHANGE) == (0, 1)


def test_subpackages_export_what_they_list():
    for name in ("envs", "road", "vehicle", "policies", "experiments"):
        package = importlib.import_module(f"highway_lc.{name}")
        assert package.__doc__, name
        for exported in package.__all__:
            assert hasattr(package, exported), f"highway_lc.{name}.{exported}"


def test_registered_entry_points_and_shipped_model_exist():
    import gymnasium as gym

    import highway_lc
    from highway_lc.experiments.evaluation import PRETRAINED_MODEL

    for env_id in highway_lc.ENV_IDS:
        module, _, attr = gym.spec(env_id).entry_point.partition(":")
        assert hasattr(importlib.import_module(module), attr), env_id
    assert PRETRAINED_MODEL.is_file()


@pytest.mark.parametrize(
    "model, timesteps",
    [
        ("PRETRAINED_MODEL", 2_002_944),  # the shipped model (issue 17's paper-scale run)
        # the first shipped model, which pickles highway_lc.training.LinearAnneal (the path before the layout)
        (f"Path({str(Path(__file__).parent.parent / 'results/history_30k/safe_ppo_30k.zip')!r})", 30_720),
    ],
)
def test_shipped_models_load_without_the_old_class_paths(model, timesteps):
    # Loading must not need the old module paths (nor warn).
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from highway_lc._moved import _MovedModuleFinder\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _MovedModuleFinder)]\n"
        "from highway_lc.experiments.evaluation import PRETRAINED_MODEL, load_model\n"
        f"model = load_model({model})\n"
        f"assert model.num_timesteps == {timesteps}, model.num_timesteps\n"
        "assert not [name for name in sys.modules if name.startswith('highway_lc.training')]\n"
    )
    subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c", code], check=True)


def test_old_training_path_still_unpickles_the_schedule():
    # Runs saved before the split pickle highway_lc.training.LinearAnneal and
    # highway_lc.experiments.training.LinearAnneal: both must resolve to the one class.
    from highway_env import utils

    from highway_lc.experiments.training.schedules import LinearAnneal

    assert utils.class_from_path("highway_lc.experiments.training.LinearAnneal") is LinearAnneal
    sys.modules.pop("highway_lc.training", None)  # an earlier test may have imported (and cached) the alias
    with pytest.warns(DeprecationWarning):
        importlib.import_module("highway_lc.training")
    assert utils.class_from_path("highway_lc.training.LinearAnneal") is LinearAnneal
