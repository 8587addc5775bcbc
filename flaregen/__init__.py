"""flaregen: a code-generating compiler of polynomial-optics evaluators for lens flares.

Pipeline (each stage imports only earlier ones): lens -> trace -> ghosts -> poly -> passes ->
codegen -> build -> render -> bench. See ``README.md`` for the conventions; the names below
are the public API.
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
from .render import PointLight, RenderSettings, Session, render, render_scene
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
    "refit",
    "render",
    "render_scene",
    "render_sequence",
    "trace",
]
