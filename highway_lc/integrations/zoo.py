"""rl-zoo3 integration: the hyperparameter file shipped with the package, as a path and as a module.

``python -m rl_zoo3.train --conf-file`` takes a YAML file or a Python module with a ``hyperparams``
dict; both work::

    python -m rl_zoo3.train --algo ppo --env exit-lane-change-v0 --gym-packages highway_lc \\
        --conf-file highway_lc.integrations.zoo
    python -m rl_zoo3.train ... --conf-file "$(python -m highway_lc.integrations.zoo)"   # prints the YAML's path
"""

from __future__ import annotations

from pathlib import Path

import yaml

#: The rl-zoo3 hyperparameter file (package data).
HYPERPARAMS_FILE = Path(__file__).resolve().parent / "rl_zoo3.yaml"

#: ``{env id: hyperparameters}``, what rl-zoo3 reads from a ``--conf-file`` module.
hyperparams: dict = yaml.safe_load(HYPERPARAMS_FILE.read_text())

if __name__ == "__main__":
    print(HYPERPARAMS_FILE)
