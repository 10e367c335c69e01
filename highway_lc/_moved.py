"""Old flat module paths (``highway_lc.env``, ``highway_lc.shield``, ...) as deprecated aliases.

The modules moved into subpackages; a user's ``import highway_lc.training``, a config's class path
(``other_vehicles_type: highway_lc.traffic.TrafficVehicle``) or a pickle that names an old path (the
shipped model pickles ``highway_lc.training.LinearAnneal``) must still resolve for one release. An
alias is the moved module itself (one module object under two names), so classes keep their identity.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

#: Old module path -> new module path. ``highway_lc.road`` and ``highway_lc.vehicle`` are packages that
#: re-export their old names, so they are not aliases.
MOVED_MODULES: dict[str, str] = {
    "highway_lc.env": "highway_lc.envs.env",
    "highway_lc.action": "highway_lc.envs.action",
    "highway_lc.observation": "highway_lc.envs.observation",
    "highway_lc.reward": "highway_lc.envs.reward",
    "highway_lc.registration": "highway_lc.envs.registration",
    "highway_lc.traffic": "highway_lc.road.traffic",
    "highway_lc.lateral": "highway_lc.vehicle.lateral",
    "highway_lc.neighbours": "highway_lc.vehicle.neighbours",
    "highway_lc.fast_road": "highway_lc.backends.fast_road",
    "highway_lc.sumo": "highway_lc.backends.sumo",
    "highway_lc.sumo.env": "highway_lc.backends.sumo.env",
    "highway_lc.sumo.network": "highway_lc.backends.sumo.network",
    "highway_lc.sumo.simulation": "highway_lc.backends.sumo.simulation",
    "highway_lc.baselines": "highway_lc.policies.baselines",
    "highway_lc.shield": "highway_lc.policies.shield",
    "highway_lc.training": "highway_lc.experiments.training",
    "highway_lc.evaluation": "highway_lc.experiments.evaluation",
    "highway_lc.crosssim": "highway_lc.experiments.crosssim",
    "highway_lc.rendering": "highway_lc.experiments.rendering",
}


class _AliasLoader(importlib.abc.Loader):
    """Loads an old path as the already-imported new module (warning once per old path)."""

    def __init__(self, new_name: str) -> None:
        self.new_name = new_name

    def create_module(self, spec: importlib.machinery.ModuleSpec):
        warnings.warn(
            f"{spec.name} moved to {self.new_name}; the old path will be removed in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(self.new_name)

    def exec_module(self, module) -> None:
        # The new module is already executed; the import system only records it under the old name.
        pass


class _MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Meta path finder answering only for :data:`MOVED_MODULES`."""

    def find_spec(self, fullname: str, path=None, target=None):
        new_name = MOVED_MODULES.get(fullname)
        if new_name is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new_name))


def install() -> None:
    """Put the alias finder on ``sys.meta_path``; calling it again does nothing."""
    if not any(isinstance(finder, _MovedModuleFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _MovedModuleFinder())
