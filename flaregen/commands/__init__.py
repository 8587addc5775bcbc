"""CLI subcommands, one module per group; each module has ``register(subparsers)``."""

from __future__ import annotations

from importlib import import_module

from ..settings import LENS_HELP

__all__ = ["LENS_HELP", "register_all"]

_MODULES = ("lens_commands", "poly_commands", "build_commands", "render_commands",
            "bench_commands", "report_commands", "cache_commands", "sequence_commands",
            "view_commands")


def register_all(subparsers) -> None:
    for name in _MODULES:
        import_module(f"{__name__}.{name}").register(subparsers)
