"""Per-light kernels: the render kernel set of one point light, refitted over its pupil.

Takes a lens, a point light's raw direction (dx, dy), the render's paths and wavelengths and
a target error in sensor pixels; returns ``{kernel name: system}`` named and laid out as
:func:`flaregen.kernels.lens_kernels` (baked layout) names them, so the code generator, the
cache and the renderer take them as they are. Every kernel lives on the pupil (x, y) with zero
direction exponents: a 4-input kernel the renderer calls with the light's direction as always.
Per path, at the middle wavelength, it is the cheaper in FP operations per ray of (a) one
polynomial of the lowest degree in :data:`DEGREES` within ``target_px`` on validation rays and
(b) adaptive pupil pieces of degree :data:`PIECE_DEGREE` (a
:class:`~flaregen.poly.piecewise.PiecewiseSystem`, compiled as a piecewise unit: a grid lookup
per ray, then straight-line runs of one piece); the other wavelengths refit the same degree or
the same partition, so a path's kernels share one compiled unit. Outputs are the renderer's:
sensor ray, stop crossings, the rims that vignette the path, the Jacobian by differentiation
(per piece).
"""

from __future__ import annotations

import numpy as np

from .errors import FitError
from .kernels import kernel_name
from .lens.model import Lens
from .outputs import render_outputs
from .passes.piecewise_fit import fit_piecewise, refit_partition
from .path import path_events, path_label, reflection_events
from .poly.jacobian import with_jacobian
from .poly.piecewise import PiecewiseSystem
from .poly.system import PolySystem
from .vignetting import clipping_events

__all__ = ["DEGREES", "PIECE_DEGREE", "per_light_kernels", "per_light_recipe",
           "per_light_system"]

DEGREES = (5, 7, 9, 11, 13, 15)
PIECE_DEGREE = 7
METHOD_VERSION = 3  # enters the cache key: raise it when the fitting changes its results


def _outputs(lens: Lens, path, incidence: bool = False):
    n_stop = sum(1 for ev in path_events(lens, path) if ev.surface == lens.stop_index)
    cosines = reflection_events(lens, path) if incidence else ()
    return render_outputs(n_stop, clipping_events(lens, path), incidence=cosines)


def per_light_system(lens: Lens, path, direction_raw, wavelength_nm: float, degree: int,
                     target_px: float = 0.1, outputs=None) -> tuple[PolySystem, float]:
    """One pupil polynomial of ``path`` for a light of raw direction (dx, dy) and its
    validation max error (px)."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    system, log = fit_piecewise(lens, path, wavelength_nm, degree, target_px, direction=d,
                                outputs=outputs or _outputs(lens, path), max_pieces=1)
    return system.pieces[0], log.max_error_px


def _choose(lens: Lens, path, direction_raw, wavelength_nm: float, target_px: float,
            outputs):
    """The path's kernel at one wavelength: the cheaper (FP operations per ray) of the
    lowest-degree single pupil polynomial and the pupil pieces of degree
    :data:`PIECE_DEGREE` that meet the target on validation rays."""
    from .costmodel import flops_per_ray

    options = []
    for degree in DEGREES:
        single, err = per_light_system(lens, path, direction_raw, wavelength_nm, degree,
                                       target_px, outputs)
        if err <= target_px:
            options.append(single)
            break
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    pieces, log = fit_piecewise(lens, path, wavelength_nm, PIECE_DEGREE, target_px,
                                direction=d, outputs=outputs)
    if log.max_error_px <= target_px or not options:
        options.append(pieces if pieces.n_pieces > 1 else pieces.pieces[0])
    return min(options, key=flops_per_ray)


def per_light_kernels(lens: Lens, direction_raw, paths: list, wavelengths,
                      target_px: float = 0.1, jacobian: bool = False,
                      report=None, incidence: bool = False) -> dict:
    """The kernels of every path and wavelength for one light (see the module docstring;
    ``incidence`` adds the reflections' incidence cosines, fitted like the other outputs).

    ``report(done, total, label)`` is called after each path."""
    wls = np.asarray(wavelengths, dtype=float)
    middle = float(wls[len(wls) // 2])
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    systems: dict = {}
    for i, path in enumerate(paths):
        outputs = _outputs(lens, path, incidence)
        try:
            chosen = _choose(lens, path, direction_raw, middle, target_px, outputs)
        except FitError:
            continue  # no ray of this path lands for this light: it draws nothing
        piecewise = isinstance(chosen, PiecewiseSystem)
        for k, wl in enumerate(wls):
            if float(wl) == middle:
                system = chosen
            elif piecewise:
                system = refit_partition(chosen, lens, path, float(wl), d, outputs)
            else:
                try:
                    system = per_light_system(lens, path, direction_raw, float(wl),
                                              chosen.degree, target_px, outputs)[0]
                except FitError:  # too few rays land at this wavelength to refit
                    system = chosen
            if jacobian:
                system = system.map_pieces(with_jacobian) if piecewise else with_jacobian(
                    system)
            systems[kernel_name(path, k)] = system
        if report is not None:
            report(i + 1, len(paths), path_label(path))
    return systems


def per_light_recipe(settings, emitters) -> dict:
    """What a per-light render adds to its kernels' cache key: the light's direction and the
    target (nothing without ``per_light``); refuses what per-light kernels cannot serve."""
    if not settings.per_light:
        return {}
    from .errors import OptionError

    if settings.exact:
        return {}
    if emitters.count != 1 or np.any(emitters.jitter):
        raise OptionError("--per-light needs exactly one point light (--light TX,TY); got "
                          f"{emitters.count} emitter(s)"
                          f"{' from an image' if np.any(emitters.jitter) else ''}")
    if settings.layout != "baked":
        raise OptionError("--per-light kernels are baked per wavelength; drop --layout "
                          f"{settings.layout}")
    if settings.prune or settings.refit:
        raise OptionError("--per-light kernels are fitted, not pruned or refitted; drop "
                          "--prune/--refit")
    d = emitters.directions[0]
    return {"per_light": [float(d[0]).hex(), float(d[1]).hex(), float(settings.target_px),
                          list(DEGREES), PIECE_DEGREE, METHOD_VERSION]}
