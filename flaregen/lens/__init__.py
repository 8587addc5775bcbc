"""Lens prescriptions: the model, glass dispersion, coatings, paraxial optics and the lens
formats (:mod:`flaregen.lens.formats`)."""

from .coating import Coating
from .formats import bundled_lenses, load_lens
from .glass import Medium
from .media import glass_index, resolve_medium
from .model import Lens, Sensor, Surface
from .spec import lens_from_dict
from .thinfilm import normal_reflectance as reflectance

__all__ = ["Coating", "Lens", "Medium", "Sensor", "Surface", "bundled_lenses", "glass_index",
           "lens_from_dict", "load_lens", "reflectance", "resolve_medium"]
