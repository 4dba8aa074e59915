"""Subcommands of the ``paloc`` CLI, one per module."""
