"""Where the jinja2 templates and the C++ runtime headers live.

In a source checkout (editable install) they are the top-level ``templates/`` and
``cpp_runtime/`` folders; in a wheel they are shipped inside the package as
``flaregen/templates`` and ``flaregen/cpp_runtime``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["runtime_dir", "templates_dir"]

_PACKAGE = Path(__file__).resolve().parent


def _find(name: str) -> Path:
    for candidate in (_PACKAGE / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"flaregen installation is missing its {name}/ folder "
                            f"(looked in {_PACKAGE} and {_PACKAGE.parent})")


def templates_dir() -> Path:
    return _find("templates")


def runtime_dir() -> Path:
    return _find("cpp_runtime")
