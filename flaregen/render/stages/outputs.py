"""Stage 6, outputs: each pass's layers (with its starbursts, :func:`finish_pass`) in, the
:class:`~.values.RenderResult` out (:func:`assemble`: the passes' layers summed and
gamut-fixed, the image, statistics and metadata)."""

from __future__ import annotations

import contextlib
import time
import weakref
from dataclasses import dataclass

import numpy as np

from ..._version import __version__
from ...build.core import core
from ...fitting.perlight import fitted_route
from ..spectrum import GAMUT_FLOOR, gamut_fix
from .bursts import add_starbursts
from .lights import PreparedRender
from .run import native_stats
from .values import RenderResult, RenderSettings

__all__ = ["RenderPass", "assemble", "finish_pass"]


@dataclass(frozen=True, eq=False)
class RenderPass:
    """One native call's prepared render, its layers (starbursts added) and statistics."""

    prepared: PreparedRender
    layers: list[np.ndarray]
    stats: dict


def finish_pass(p: PreparedRender, layers: list[np.ndarray], raw: dict) -> RenderPass:
    """One pass's layers with its starbursts added and its statistics: an item of
    :func:`assemble`'s ``passes``."""
    if p.settings.starburst > 0 and not p.settings.ghosts_only:
        add_starbursts(layers[0], p.lens, p.emitters, p.plan, p.settings, p.wavelengths)
    return RenderPass(p, layers, native_stats(raw, p.plan.jobs, p.paths))


def assemble(passes: list[RenderPass], settings: RenderSettings, times: dict,
             t_start: float) -> RenderResult:
    """The result of a render's passes: their layers summed (and gamut-fixed, in the
    arrays of the first pass), the image, statistics (with ``times`` and the wall time since
    ``t_start``) and metadata."""
    p = passes[0].prepared
    layers = [_summed(parts) if len(parts) > 1 else parts[0]
              for parts in zip(*(q.layers for q in passes), strict=True)]
    image, ghost_image = _image_and_ghosts(layers, settings.gamut_fix, settings.layers > 0,
                                           p.plan.threads)
    times = {"wall_seconds": time.perf_counter() - t_start, **times}
    stats = {**_merged_stats([q.stats for q in passes]), **times}
    paths = list(dict.fromkeys(path for q in passes for path in q.prepared.paths))
    methods = {q.prepared.plan.method for q in passes}
    metadata = {
        "lens": p.lens.name, "source": "; ".join(q.prepared.source_text for q in passes),
        "mode": "exact" if settings.exact else "poly",
        "method": methods.pop() if len(methods) == 1 else "mixed",
        "paths": ";".join("primary" if q is None else ",".join(map(str, q)) for q in paths),
        "wavelengths_nm": ",".join(f"{w:g}" for w in p.wavelengths),
        "samples": settings.samples,
        "form": settings.form, "kernel_forms": _kernel_forms(q.prepared.module for q in passes),
        "dtype": settings.dtype, "degree": settings.degree,
        "layout": settings.layout, "blades": settings.blades, "seed": settings.seed,
        "passes": "+".join(settings.passes) or "none", "fresnel": settings.fresnel,
        "dust": settings.dust, "version": __version__,
        **({"fitted_kernels": route, "target_px": settings.target_px}
           if (route := fitted_route(settings, p.emitters)) else {}),
    }
    named = dict(zip(p.layer_names, layers, strict=True)) if settings.layers > 0 else {}
    return RenderResult(image=image, metadata=metadata, stats=stats, layers=named,
                        ghost_image=ghost_image)


def _image_and_ghosts(layers: list[np.ndarray], fix: bool, keep: bool,
                      threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The image (the layers plus 0, gamut-fixed with ``fix``, summed in order) and the
    ghosts' image (the image less the primary layer). ``keep``: the layers are returned, so
    they keep their fixed values and the images are new arrays; else the images take the
    layers' arrays. Natively in one pass for float32 layers, shared by ``threads`` (bit for
    bit with the numpy path, a quarter of its memory traffic)."""
    if not all(x.dtype == np.float32 and x.flags.c_contiguous and x.ndim == 3
               and x.shape[2] == 3 for x in layers):
        return _numpy_image_and_ghosts(layers, fix)
    two = len(layers) > 1
    image = np.empty_like(layers[0]) if keep else layers[-1]
    ghost = (np.empty_like(image) if keep else layers[0]) if two else None
    core().combine_layers(layers, GAMUT_FLOOR if fix else -1.0, image, ghost, keep, threads)
    return image, ghost if two else np.zeros_like(image)


def _numpy_image_and_ghosts(layers: list[np.ndarray],
                            fix: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_image_and_ghosts` in numpy (the layers fixed in place, the images new)."""
    for layer in layers:
        np.add(layer, 0.0, out=layer)
        if fix:
            gamut_fix(layer, GAMUT_FLOOR, out=layer)
    image = layers[0].copy()
    for layer in layers[1:]:
        image += layer
    return image, image - layers[0] if len(layers) > 1 else np.zeros_like(image)


def _summed(parts) -> np.ndarray:
    """``sum(parts)`` (0 + a + b + ...: -0.0 becomes 0.0) in the first pass's array: a fresh
    24 MB array costs a warm 1920 px render 0.02-0.03 s of page faults."""
    total = np.add(parts[0], 0.0, out=parts[0])
    for part in parts[1:]:
        total += part
    return total


def _merged_stats(parts: list[dict]) -> dict:
    """The statistics of several passes of one render: counts and seconds add up."""
    if len(parts) == 1:
        return parts[0]
    merged = {key: sum(p[key] for p in parts) for key in parts[0]
              if key not in ("threads", "per_job", "ghost_landing_share")}
    merged["threads"] = parts[0]["threads"]
    merged["per_job"] = [job for p in parts for job in p["per_job"]]
    evals = merged["ghost_evaluated"]
    merged["ghost_landing_share"] = merged["ghost_landed"] / evals if evals else 0.0
    return merged


_FORM_TALLIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _form_tally(module) -> dict[str, int]:
    """How many of ``module``'s kernels are in each form (kept per module: a session's
    frames share it)."""
    try:
        return _FORM_TALLIES[module]
    except (KeyError, TypeError):
        pass
    tally: dict[str, int] = {}
    for kernel in getattr(module, "kernels", ()):
        tally[kernel.form] = tally.get(kernel.form, 0) + 1
    with contextlib.suppress(TypeError):  # (None, as exact renders have, is not kept)
        _FORM_TALLIES[module] = tally
    return tally


def _kernel_forms(modules) -> str:
    """The forms the kernels of a render ran in, as ``form:count`` (``auto`` picks per
    kernel); ``none`` without kernels."""
    tally: dict[str, int] = {}
    for module in modules:
        for form, count in _form_tally(module).items():
            tally[form] = tally.get(form, 0) + count
    return ",".join(f"{form}:{n}" for form, n in sorted(tally.items())) or "none"
