"""CLI subcommands, one module per group; each module has ``register(subparsers)``."""

from __future__ import annotations

from importlib import import_module

from ..settings import LENS_HELP

__all__ = ["COMMANDS", "LENS_HELP", "register_all"]

_MODULES = ("lens_commands", "poly_commands", "build_commands", "render_commands",
            "bench_commands", "report_commands", "cache_commands", "sequence_commands",
            "view_commands")
#: subcommand -> the module that registers it (the CLI imports only that one to run it)
COMMANDS = {"lenses": "lens_commands", "convert": "lens_commands", "info": "lens_commands",
            "ghosts": "lens_commands", "accuracy": "poly_commands",
            "generate": "build_commands", "build": "build_commands",
            "render": "render_commands", "compare": "render_commands",
            "bench": "bench_commands", "report": "report_commands", "cache": "cache_commands",
            "sequence": "sequence_commands", "bench-sequence": "sequence_commands",
            "view": "view_commands"}


def register_all(subparsers, command: str | None = None) -> None:
    """Register every subcommand, or only the module of ``command`` (a key of
    :data:`COMMANDS`; any other value registers all)."""
    names = (COMMANDS[command],) if command in COMMANDS else _MODULES
    for name in names:
        import_module(f"{__name__}.{name}").register(subparsers)
