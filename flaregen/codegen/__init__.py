"""Code generation: lower PolySystems to kernel IR, print C++ through jinja2 templates."""

from .emit import generate, write_sources
from .forms import FORMS, Lowered, lower
from .sources import GeneratedSources, KernelSpec

__all__ = ["FORMS", "GeneratedSources", "KernelSpec", "Lowered", "generate", "lower",
           "write_sources"]
