"""Truncated polynomial algebra, polynomial systems and ghost ray-transfer systems."""

from .algebra import TPS, compose, variables
from .basis import Basis, basis
from .system import PolySystem, SystemInfo
from .transfer import ghost_system

__all__ = ["TPS", "Basis", "PolySystem", "SystemInfo", "basis", "compose", "ghost_system",
           "variables"]
