"""Fitted kernels: per path, polynomials or pieces fitted against the exact tracer to a target.

Two routes, both returning ``{kernel name: system}`` named and laid out as
:func:`flaregen.kernels.lens_kernels` (baked layout) names them, so the code generator, the
cache and the renderer take them as they are:

- :func:`per_light_kernels`: the kernels of one point light's raw direction (dx, dy), fitted
  over the pupil only. Every kernel lives on the pupil (x, y) with zero direction exponents:
  a 4-input kernel the renderer calls with the light's direction as always. Per path, at the
  middle wavelength, it is the cheaper in FP operations per ray of (a) one polynomial of the
  lowest degree in :data:`DEGREES` within ``target_px`` on validation rays and (b) adaptive
  pupil pieces of degree :data:`PIECE_DEGREE` (fitted only when they could be cheaper).
- :func:`piecewise_kernels`: kernels over the whole domain (pupil and direction, any light
  or image source): adaptive pieces of degree :data:`GENERAL_DEGREE` over positions and
  directions, at most :data:`GENERAL_MAX_PIECES` per path. They do not reach every target:
  a path whose pieces stay above it is reported by a :class:`~flaregen.errors.FitWarning`
  with the error its pieces reach.

Pieces are :class:`~flaregen.poly.piecewise.PiecewiseSystem` s, compiled as piecewise units
(a grid lookup per ray, then straight-line runs of one piece). The other wavelengths refit
the same degree or the same partition, so a path's kernels share one compiled unit. Outputs
are the renderer's: sensor ray, stop crossings, the rims that vignette the path, the
incidence cosines with ``incidence``, the Jacobian by differentiation (per piece).
"""

from __future__ import annotations

import warnings

import numpy as np

from .errors import FitError, FitWarning
from .kernels import kernel_name
from .lens.model import Lens
from .outputs import render_outputs
from .passes.piecewise_fit import fit_piecewise, refit_partition
from .path import path_events, path_label, reflection_events
from .poly.jacobian import with_jacobian
from .poly.piecewise import PiecewiseSystem
from .poly.system import PolySystem
from .vignetting import clipping_events

__all__ = ["DEGREES", "GENERAL_DEGREE", "GENERAL_MAX_PIECES", "PIECE_DEGREE",
           "fitted_recipe", "per_light_kernels", "per_light_system", "piecewise_kernels"]

DEGREES = (5, 7, 9, 11, 13, 15)
PIECE_DEGREE = 7
GENERAL_DEGREE = 5
GENERAL_MAX_PIECES = 16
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
    from .costmodel import PIECE_RUN_FLOPS, flops_per_ray

    options, tried = [], {}
    for degree in DEGREES:
        single, err = per_light_system(lens, path, direction_raw, wavelength_nm, degree,
                                       target_px, outputs)
        tried[degree] = single
        if err <= target_px:
            options.append(single)
            break
    # pieces cost at least one piece of PIECE_DEGREE and the run overhead: skip fitting them
    # when a single polynomial within the target is already as cheap
    if options and PIECE_DEGREE in tried and flops_per_ray(options[0]) <= (
            flops_per_ray(tried[PIECE_DEGREE]) + PIECE_RUN_FLOPS):
        return options[0]
    if options and options[0].degree <= PIECE_DEGREE:
        return options[0]
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    pieces, log = fit_piecewise(lens, path, wavelength_nm, PIECE_DEGREE, target_px,
                                direction=d, outputs=outputs)
    if log.max_error_px <= target_px or not options:
        options.append(pieces if pieces.n_pieces > 1 else pieces.pieces[0])
    return min(options, key=flops_per_ray)


def per_light_kernels(lens: Lens, direction_raw, paths: list, wavelengths,
                      target_px: float = 0.1, jacobian: bool = False,
                      report=None, incidence: bool = False, on_path=None) -> dict:
    """The kernels of every path and wavelength for one light (see the module docstring;
    ``incidence`` adds the reflections' incidence cosines, fitted like the other outputs).

    ``report(done, total, label)`` is called after each path, ``on_path(systems)`` with
    each path's kernels (e.g. to start compiling them)."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine

    def choose(path, wl, outputs):
        return _choose(lens, path, direction_raw, wl, target_px, outputs)

    def other(chosen, path, wl, outputs):
        return per_light_system(lens, path, direction_raw, wl, chosen.degree, target_px,
                                outputs)[0]

    return _fitted(lens, paths, wavelengths, d, choose, other, jacobian, report, incidence,
                   on_path)


def piecewise_kernels(lens: Lens, paths: list, wavelengths, target_px: float = 0.1,
                      jacobian: bool = False, report=None, incidence: bool = False,
                      on_path=None, degree: int = GENERAL_DEGREE,
                      max_pieces: int = GENERAL_MAX_PIECES) -> dict:
    """The kernels of every path and wavelength over the whole domain: adaptive pieces over
    positions and directions (see the module docstring); warns of paths above the target.
    ``report`` and ``on_path`` as for :func:`per_light_kernels`."""

    def choose(path, wl, outputs):
        system, log = fit_piecewise(lens, path, wl, degree, target_px, outputs=outputs,
                                    max_pieces=max_pieces)
        if log.max_error_px > target_px:
            why = (f"the limit of {max_pieces} pieces" if system.n_pieces >= max_pieces
                   else "no split of the worst piece lowered its error")
            warnings.warn(FitWarning(
                f"path {path_label(path)}: {system.n_pieces} piece(s) of degree {degree} "
                f"reach {log.max_error_px:.3g} px on validation rays, above --target-px "
                f"{target_px:g} ({why})"), stacklevel=3)
        return system if system.n_pieces > 1 else system.pieces[0]

    def other(chosen, path, wl, outputs):
        return fit_piecewise(lens, path, wl, chosen.degree, target_px, outputs=outputs,
                             max_pieces=1)[0].pieces[0]

    return _fitted(lens, paths, wavelengths, None, choose, other, jacobian, report, incidence,
                   on_path)


def _fitted(lens: Lens, paths: list, wavelengths, direction, choose, other, jacobian: bool,
            report, incidence: bool, on_path) -> dict:
    """Per path: ``choose(path, wl, outputs)`` at the middle wavelength, then the same
    partition (pieces) or degree (``other(chosen, path, wl, outputs)``) at the others."""
    wls = np.asarray(wavelengths, dtype=float)
    middle = float(wls[len(wls) // 2])
    systems: dict = {}
    for i, path in enumerate(paths):
        outputs = _outputs(lens, path, incidence)
        try:
            chosen = choose(path, middle, outputs)
        except FitError:
            continue  # no ray of this path lands (for this light): it draws nothing
        piecewise = isinstance(chosen, PiecewiseSystem)
        for k, wl in enumerate(wls):
            if float(wl) == middle:
                system = chosen
            elif piecewise:
                system = refit_partition(chosen, lens, path, float(wl), direction, outputs)
            else:
                try:
                    system = other(chosen, path, float(wl), outputs)
                except FitError:  # too few rays land at this wavelength to refit
                    system = chosen
            if jacobian:
                system = system.map_pieces(with_jacobian) if piecewise else with_jacobian(
                    system)
            systems[kernel_name(path, k)] = system
        if on_path is not None:
            on_path({kernel_name(path, k): systems[kernel_name(path, k)]
                     for k in range(len(wls))})
        if report is not None:
            report(i + 1, len(paths), path_label(path))
    return systems


def fitted_route(settings, emitters) -> str | None:
    """Which fitted kernels a render takes: ``per-light`` (``per_light``, or ``piecewise``
    with one point light), ``pieces`` (``piecewise`` with an image source) or None."""
    if settings.exact or not (settings.per_light or settings.piecewise):
        return None
    point = not np.any(emitters.jitter)
    return "per-light" if settings.per_light or point else "pieces"


def fitted_recipe(settings, emitters) -> dict:
    """What a render's fitted kernels add to their cache key: the light's direction and the
    target for per-light kernels, the target and limits for pieces (nothing for neither);
    refuses what fitted kernels cannot serve."""
    from .errors import OptionError

    route = fitted_route(settings, emitters)
    if route is None:
        return {}
    flag = "--per-light" if settings.per_light else "--piecewise"
    if settings.layout != "baked":
        raise OptionError(f"{flag} kernels are fitted per wavelength; drop --layout "
                          f"{settings.layout}")
    if settings.prune or settings.refit:
        raise OptionError(f"{flag} kernels are fitted, not pruned or refitted; drop "
                          "--prune/--refit")
    if route == "pieces":
        return {"pieces": [float(settings.target_px), GENERAL_DEGREE, GENERAL_MAX_PIECES,
                           METHOD_VERSION]}
    if emitters.count != 1 or np.any(emitters.jitter):
        raise OptionError(f"{flag} per-light kernels need exactly one point light (--light "
                          f"TX,TY; several lights render one by one); got {emitters.count} "
                          f"emitter(s){' from an image' if np.any(emitters.jitter) else ''}")
    d = emitters.directions[0]
    return {"per_light": [float(d[0]).hex(), float(d[1]).hex(), float(settings.target_px),
                          list(DEGREES), PIECE_DEGREE, METHOD_VERSION]}
