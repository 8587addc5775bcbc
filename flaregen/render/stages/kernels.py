"""Stage 2, kernels: :class:`~.optics.Optics` and the emitters in, :class:`Kernels` out: the
kernel module (:func:`flaregen.lens_kernels`, compiled and cached under the lens's optical
content; none for an exact render), the paths it serves, each path's method and layer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...build import build_recipe, no_kernels
from ...build.autoform import resolve_forms
from ...fitting.perlight import fitted_recipe, fitted_route, per_light_kernels, piecewise_kernels
from ...kernels import kernel_name, lens_kernels
from ...lens.identity import optical_key
from ...progress import StageProgress
from ..scene import Emitters
from .layers import fresnel_order, layer_names
from .optics import Optics
from .values import RenderSettings

__all__ = ["RASTER_EMITTERS", "Kernels", "path_methods", "scene_kernels"]

RASTER_EMITTERS = 256


@dataclass(frozen=True, eq=False)
class Kernels:
    """The kernel module of a render, the paths it serves (fitted kernels may serve fewer
    than ``optics.paths``), their layers (named from every path, so that the lights of a
    per-light render share them) and methods, and whether the kernels carry the Jacobian."""

    optics: Optics
    module: object
    paths: list
    layer_names: list[str]
    layer_of: tuple[int, ...]
    methods: tuple[str, ...]
    jacobian: bool


def path_methods(settings: RenderSettings, emitters: Emitters, paths: list) -> list[str]:
    """Each path's method. ``auto``: raster for point lights; for an image source, whose
    emitters have a footprint, splat for the primary image (its direction jitter integrates
    over each source pixel, so the light's image is the source resampled) and raster for the
    ghosts (per block of source pixels, :func:`..scene.clustered`: ghosts are far wider than
    the source pixels' footprints, and the raster is free of noise) while the source has at most
    :data:`RASTER_EMITTERS` emitting pixels; a larger source is splatted throughout, since
    the raster's cost grows with emitters times covered pixels."""
    if settings.method != "auto":
        return [settings.method] * len(paths)
    if not np.any(emitters.jitter):
        return ["raster"] * len(paths)
    ghosts = "raster" if emitters.count <= RASTER_EMITTERS else "splat"
    return ["splat" if p is None else ghosts for p in paths]


def kernel_module(optics: Optics, emitters: Emitters, jacobian: bool, progress: bool):
    """The kernel module of this render, looked up by the kernel lens's optical content (a
    renamed, re-described or re-coated lens hits the cache) and the kernel choices
    (angle-dependent coatings add the incidence cosines of the ghosts' reflections; with
    ``per_light``, the light's direction: :mod:`flaregen.fitting.perlight`). An exact render
    gets a module without kernels: the exact tracer serves every job, so nothing is derived
    or compiled."""
    settings, lens, paths = optics.settings, optics.kernel_lens, optics.paths
    if settings.exact:
        return no_kernels()
    ghosts = [p for p in paths if p is not None]
    recipe = {"optics": optical_key(lens), "degree": settings.degree,
              "wavelengths": settings.wavelengths, "passes": settings.passes,
              "layout": settings.layout, "paths": repr(paths), "form": settings.form,
              "dtype": settings.dtype, "jacobian": jacobian,
              **fitted_recipe(settings, emitters)}
    route = fitted_route(settings, emitters)
    incidence = settings.fresnel == "angle"
    if incidence:  # (absent when off, so that recipes made before the option still match)
        recipe["incidence"] = True

    def sources(pipe):  # units compile as their paths are derived (build.pipeline)
        def fitted(done, total, label):
            pipe.stage("derive", f"fitted {label}")

        def ready(systems):
            pipe.kernels_ready(systems, settings.form, settings.dtype)

        wls = optics.wavelengths
        if route == "per-light":
            systems = per_light_kernels(lens, emitters.directions[0], paths, wls,
                                        settings.target_px, jacobian, report=fitted,
                                        incidence=incidence, on_path=ready)
        elif route == "pieces":
            systems = piecewise_kernels(lens, paths, wls, settings.target_px, jacobian,
                                        report=fitted, incidence=incidence, on_path=ready)
        else:
            systems = lens_kernels(lens, degree=settings.degree,
                                   wavelengths=settings.wavelengths, prune=settings.passes,
                                   layout=settings.layout, primary=None in paths,
                                   ghosts=ghosts, jacobian=jacobian, incidence=incidence,
                                   on_path=ready, stage=pipe.stage)
        forms, _ = resolve_forms(systems, settings.form, settings.dtype,
                                 say=lambda text: pipe.stage("generate", text))
        pipe.stage("generate", f"{len(systems)} kernels")
        from ...codegen.emit import generate  # jinja2: only a cache miss needs it

        return generate(systems, form=forms, dtype=settings.dtype)

    with StageProgress("build", len(paths), enabled=progress) as bar:
        return build_recipe(recipe, sources, stage=bar.stage, pipelined=True)


def scene_kernels(optics: Optics, emitters: Emitters, progress: bool = False,
                  module=None) -> Kernels:
    """The kernels of ``optics`` for ``emitters`` (their kind chooses the methods and,
    per-light, the kernels); ``module``: an already built module of these optics and
    settings instead of looking it up."""
    settings, paths = optics.settings, optics.paths
    methods = path_methods(settings, emitters, paths)
    jacobian = "raster" in methods
    if module is None:
        module = kernel_module(optics, emitters, jacobian, progress)
    order = fresnel_order(optics.lens, paths) if settings.layers > 0 else []  # unused at 0
    names, layer_of = layer_names(paths, order, settings.layers)
    if fitted_route(settings, emitters):  # paths no ray of the fit lands on have no kernel
        have = {k.name for k in module.kernels}
        kept = [i for i, p in enumerate(paths) if kernel_name(p, 0) in have]
        paths, layer_of = [paths[i] for i in kept], [layer_of[i] for i in kept]
        methods = path_methods(settings, emitters, paths)
    return Kernels(optics, module, paths, names, tuple(layer_of), tuple(methods), jacobian)
