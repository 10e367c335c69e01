"""The subcommands of ``highway-lc``, one module each: ``add_parser(sub)`` defines its options and
``cmd_<name>(args) -> int`` runs it (bad input: :class:`~highway_lc.errors.UserError`)."""
