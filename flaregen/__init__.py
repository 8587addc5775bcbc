"""flaregen: a code-generating compiler of polynomial-optics evaluators for lens flares.

Pipeline (each stage imports only earlier ones): lens -> trace -> ghosts -> poly -> passes ->
codegen -> build -> render -> bench. The conventions are in the documentation
(``docs/src/reference/conventions.md``); the names below are the public API.
``flaregen.render`` is the rendering package; its function that returns the image alone is
:func:`render_image`.
"""

from __future__ import annotations

from . import errors
from ._version import __version__
from .accuracy import AccuracyReport, measure_accuracy
from .build import Module, build
from .codegen import GeneratedSources, generate
from .ghosts import Ghost, enumerate_ghosts, path_transmission
from .jit import compile_systems as compile
from .kernels import lens_kernels
from .lens import Lens, glass_index, load_lens
from .passes import apply_passes, bake, prune, refit
from .poly import PolySystem, ghost_system
from .render import PointLight, RenderSettings, Session, rank_ghosts, render_image, render_scene
from .sequence import Shot, render_sequence
from .trace import TraceResult, trace

__all__ = [
    "AccuracyReport",
    "GeneratedSources",
    "Ghost",
    "Lens",
    "Module",
    "PointLight",
    "PolySystem",
    "RenderSettings",
    "Session",
    "Shot",
    "TraceResult",
    "__version__",
    "apply_passes",
    "bake",
    "build",
    "compile",
    "enumerate_ghosts",
    "errors",
    "generate",
    "ghost_system",
    "glass_index",
    "lens_kernels",
    "load_lens",
    "measure_accuracy",
    "path_transmission",
    "prune",
    "rank_ghosts",
    "refit",
    "render_image",
    "render_scene",
    "render_sequence",
    "trace",
]
