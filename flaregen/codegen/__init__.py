"""Code generation: lower PolySystems to kernel IR, print C++ through jinja2 templates.

The names below are imported on first use (:mod:`flaregen.lazy`): the IR and forms do not
need jinja2, which only :mod:`.emit` imports."""

from ..lazy import lazy_exports

_LAZY = {
    "generate": ("emit", "generate"),
    "write_sources": ("emit", "write_sources"),
    "FORMS": ("forms", "FORMS"),
    "Lowered": ("forms", "Lowered"),
    "lower": ("forms", "lower"),
    "GeneratedSources": ("sources", "GeneratedSources"),
    "KernelSpec": ("sources", "KernelSpec"),
}
__getattr__, __dir__ = lazy_exports(__name__, _LAZY)

__all__ = ["FORMS", "GeneratedSources", "KernelSpec", "Lowered", "generate", "lower",
           "write_sources"]
