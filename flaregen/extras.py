"""Optional dependencies (pip extras): a clear error when a feature's extra is missing."""

from __future__ import annotations

import importlib.util

from .errors import MissingExtraError

__all__ = ["EXTRAS", "require_extra"]

#: extra -> the modules it must provide
EXTRAS = {"farm": ("dask", "distributed")}


def require_extra(extra: str, feature: str) -> None:
    """Raise :class:`MissingExtraError` naming ``feature`` and ``pip install
    'flaregen[extra]'`` unless every module of ``extra`` can be imported."""
    missing = [m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None]
    if missing:
        raise MissingExtraError(f"{feature} needs {' and '.join(missing)}, which are not "
                                f"installed; accepted: pip install 'flaregen[{extra}]'")
