"""Subcommands of the ``sgdn`` CLI; see :mod:`sgdn.cli` for the module contract."""
