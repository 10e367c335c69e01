"""The package's version, in a module of its own so that any layer can read it without importing the package's
facade (``highway_lc/__init__`` imports the envs, policies and experiments)."""

__version__ = "0.1.0"
