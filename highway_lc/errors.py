"""The error of bad user input, for every layer: the command line prints it as one line and exits with 2.

A lower layer (config loading, an experiment's spec) raises :class:`UserError` for what the user gave; it
never imports the command line to say so.
"""

from __future__ import annotations


class UserError(Exception):
    """Bad user input (a file, an option, a value): its message is one line naming the problem."""
