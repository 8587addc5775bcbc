"""flaregen: a code-generating compiler of polynomial-optics evaluators for lens flares.

Pipeline (each stage imports only earlier ones): lens -> trace -> ghosts -> poly -> systems ->
passes -> codegen -> build -> render -> bench. See ``README.md`` for the conventions.
"""

from __future__ import annotations

__version__ = "0.1.0"

from . import errors
from .ghosts import Ghost, enumerate_ghosts, path_transmission
from .lens import Lens, glass_index, load_lens
from .trace import TraceResult, trace

__all__ = [
    "Ghost",
    "Lens",
    "TraceResult",
    "__version__",
    "enumerate_ghosts",
    "errors",
    "glass_index",
    "load_lens",
    "path_transmission",
    "trace",
]
