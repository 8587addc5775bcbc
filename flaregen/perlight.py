"""Per-light kernels: the render kernel set of one point light, refitted over its pupil.

Takes a lens, a point light's raw direction (dx, dy), the render's paths and wavelengths and
a target error in sensor pixels; returns ``{kernel name: PolySystem}`` named and laid out as
:func:`flaregen.kernels.lens_kernels` (baked layout) names them, so the code generator, the
cache and the renderer take them as they are. Every kernel is one polynomial over the pupil
(x, y) with zero direction exponents: an ordinary 4-input system the renderer calls with the
light's direction as always. Per path the degree is the lowest of :data:`DEGREES` whose fit
at the middle wavelength is within ``target_px`` on validation rays (clipped landing rays
apart from the fit rays); every wavelength of the path is then fitted at that degree, so the
path's kernels share one structure (one compiled unit). Outputs are the renderer's: sensor
ray, stop crossings, the rims that vignette the path, the Jacobian by differentiation.

Why one polynomial and not pieces: at a fixed direction the map is smooth enough that one
polynomial of degree <= 15 in two inputs (at most 136 terms per output, about a degree-5
polynomial in four inputs) meets 0.1 px on the double Gauss 2-bounce paths (measured, see
the README); pieces reach it at a lower degree (:mod:`flaregen.poly.piecewise`) but need the
renderer to group its pupil cells by piece, which it does not do yet.
"""

from __future__ import annotations

import numpy as np

from .errors import FitError
from .kernels import kernel_name
from .lens.model import Lens
from .outputs import render_outputs
from .passes.piecewise_fit import fit_piecewise
from .path import path_events, path_label
from .poly.jacobian import with_jacobian
from .poly.system import PolySystem
from .vignetting import clipping_events

__all__ = ["DEGREES", "per_light_kernels", "per_light_system"]

DEGREES = (5, 7, 9, 11, 13, 15)


def _outputs(lens: Lens, path):
    n_stop = sum(1 for ev in path_events(lens, path) if ev.surface == lens.stop_index)
    return render_outputs(n_stop, clipping_events(lens, path))


def per_light_system(lens: Lens, path, direction_raw, wavelength_nm: float, degree: int,
                     target_px: float = 0.1, outputs=None) -> tuple[PolySystem, float]:
    """One pupil polynomial of ``path`` for a light of raw direction (dx, dy) and its
    validation max error (px)."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    system, log = fit_piecewise(lens, path, wavelength_nm, degree, target_px, direction=d,
                                outputs=outputs or _outputs(lens, path), max_pieces=1)
    return system.pieces[0], log.max_error_px


def per_light_kernels(lens: Lens, direction_raw, paths: list, wavelengths,
                      target_px: float = 0.1, jacobian: bool = False,
                      report=None) -> dict[str, PolySystem]:
    """The kernels of every path and wavelength for one light (see the module docstring).

    ``report(done, total, label)`` is called after each path."""
    wls = np.asarray(wavelengths, dtype=float)
    middle = float(wls[len(wls) // 2])
    systems: dict[str, PolySystem] = {}
    for i, path in enumerate(paths):
        outputs = _outputs(lens, path)
        try:
            for degree in DEGREES:
                chosen, err = per_light_system(lens, path, direction_raw, middle, degree,
                                               target_px, outputs)
                if err <= target_px:
                    break
        except FitError:
            continue  # no ray of this path lands for this light: it draws nothing
        for k, wl in enumerate(wls):
            system = chosen if float(wl) == middle else per_light_system(
                lens, path, direction_raw, float(wl), degree, target_px, outputs)[0]
            system = system.with_terms(system.exponents, system.coefficients,
                                       f"per-light:{path_label(path)}")
            systems[kernel_name(path, k)] = with_jacobian(system) if jacobian else system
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
    return {"per_light": [float(d[0]).hex(), float(d[1]).hex(), float(settings.target_px)]}
