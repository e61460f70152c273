"""Subcommands of the ``lics`` command line (each: ``add_arguments(parser)`` and ``run(args) -> int``)."""

from __future__ import annotations
