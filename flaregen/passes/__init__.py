"""Passes PolySystem -> PolySystem: pruning, baking and refitting, registered by name."""

from .bake import bake
from .prune import PRUNE_METHODS, prune
from .refit import refit
from .registry import PASSES, PassSpec, apply_passes, parse_pass

__all__ = ["PASSES", "PRUNE_METHODS", "PassSpec", "apply_passes", "bake", "parse_pass", "prune",
           "refit"]
