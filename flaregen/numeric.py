"""Small numeric helpers shared by every stage (no flaregen imports)."""

from __future__ import annotations

import numpy as np

__all__ = ["sqrt"]


def sqrt(x):
    """Square root of a float, an array or any object with a ``sqrt()`` method (a TPS)."""
    return x.sqrt() if hasattr(x, "sqrt") else np.sqrt(x)
