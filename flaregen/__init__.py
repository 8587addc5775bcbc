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
from .lazy import lazy_exports

#: public name -> (module, attribute): imported on first use (PEP 562), so that a command
#: imports only what it runs (``flaregen render`` needs neither the code generator nor the
#: accuracy tools)
_LAZY = {
    "AccuracyReport": ("accuracy", "AccuracyReport"),
    "measure_accuracy": ("accuracy", "measure_accuracy"),
    "GeneratedSources": ("codegen", "GeneratedSources"),
    "generate": ("codegen", "generate"),
    "Ghost": ("ghosts", "Ghost"),
    "enumerate_ghosts": ("ghosts", "enumerate_ghosts"),
    "path_transmission": ("ghosts", "path_transmission"),
    "compile": ("jit", "compile_systems"),
    "lens_kernels": ("kernels", "lens_kernels"),
    "Lens": ("lens", "Lens"),
    "glass_index": ("lens", "glass_index"),
    "load_lens": ("lens", "load_lens"),
    "apply_passes": ("passes", "apply_passes"),
    "bake": ("passes", "bake"),
    "prune": ("passes", "prune"),
    "refit": ("passes", "refit"),
    "PolySystem": ("poly", "PolySystem"),
    "ghost_system": ("poly", "ghost_system"),
    "PointLight": ("render", "PointLight"),
    "RenderSettings": ("render", "RenderSettings"),
    "Session": ("render", "Session"),
    "rank_ghosts": ("render", "rank_ghosts"),
    "render_image": ("render", "render_image"),
    "render_scene": ("render", "render_scene"),
    "Shot": ("sequence", "Shot"),
    "render_sequence": ("sequence", "render_sequence"),
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)

# functions named like their modules are bound now: importing the module later (as the
# render does) would otherwise leave the module under the name
from .build import Module, build  # noqa: E402
from .trace import TraceResult, trace  # noqa: E402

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
