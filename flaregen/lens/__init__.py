"""Lens prescriptions: the model, glass dispersion, coatings, paraxial optics and readers."""

from .coating import Coating, reflectance
from .glass import Medium, glass_index, resolve_medium
from .model import Lens, Sensor, Surface
from .spec import bundled_lenses, lens_from_dict, load_lens

__all__ = ["Coating", "Lens", "Medium", "Sensor", "Surface", "bundled_lenses", "glass_index",
           "lens_from_dict", "load_lens", "reflectance", "resolve_medium"]
