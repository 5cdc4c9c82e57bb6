"""The ``drlr`` command (:mod:`drlr.cli.main`); ``python -m drlr.cli`` runs it too."""

from drlr.cli.main import COMMANDS, build_parser, main

__all__ = ["COMMANDS", "build_parser", "main"]
