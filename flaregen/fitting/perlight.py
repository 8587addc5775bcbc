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
  or image source): adaptive pieces over positions and directions at each degree of
  :data:`GENERAL_DEGREES` in turn (the cheapest within the target, else the most accurate),
  at most :data:`GENERAL_MAX_PIECES` per path. They do not reach every target:
  a path whose pieces stay above it is reported by a :class:`~flaregen.errors.FitWarning`
  with the error its pieces reach.

Pieces are :class:`~flaregen.poly.piecewise.PiecewiseSystem` s, compiled as piecewise units
(a grid lookup per ray, then straight-line vector blocks: blocks of one piece in place, the
other rays grouped by piece). The other wavelengths refit the same degree or the same
partition, so a path's kernels share one compiled unit. Outputs
are the renderer's: sensor ray, stop crossings, the rims that vignette the path, the
incidence cosines with ``incidence``, the Jacobian by differentiation (per piece).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import FitError, FitWarning, OptionError
from ..kernels import kernel_name
from ..lens.model import Lens
from ..outputs import render_outputs
from ..path import path_events, path_label, reflection_events
from ..poly.jacobian import with_jacobian
from ..poly.piecewise import PiecewiseSystem
from ..poly.system import PolySystem
from ..vignetting import clipping_events
from .costmodel import PIECE_RUN_FLOPS, flops_per_ray
from .errormap import sensor_errors_px
from .fitdata import box_samples
from .piecewise import fit_piecewise, refit_partition

__all__ = ["DEGREES", "GENERAL_DEGREES", "GENERAL_MAX_PIECES", "PIECE_DEGREE",
           "check_fitted_options", "fitted_recipe", "per_light_kernels", "per_light_system",
           "piecewise_kernels"]

DEGREES = (5, 7, 9, 11, 13, 15)
PIECE_DEGREE = 7
GENERAL_DEGREES = (5, 7)
GENERAL_MAX_PIECES = 32
SAFETY = 0.7  # a fit is accepted when its validation max is below SAFETY x the target
CHECK_RAYS, CHECK_SEED = 5000, 1_000_003  # rays checking pieces refitted at a wavelength
METHOD_VERSION = 5  # enters the cache key: raise it when the fitting changes its results


def _outputs(lens: Lens, path, incidence: bool = False):
    n_stop = sum(1 for ev in path_events(lens, path) if ev.surface == lens.stop_index)
    cosines = reflection_events(lens, path) if incidence else ()
    return render_outputs(n_stop, clipping_events(lens, path), incidence=cosines)


def _as_kernel(system: PiecewiseSystem):
    """What a fitted partition compiles as: its one polynomial, or the pieces."""
    return system if system.n_pieces > 1 else system.pieces[0]


def check_fitted_options(flag: str, layout: str, prune, refit: bool) -> None:
    """Fitted kernels are fitted per wavelength, neither pruned nor refitted: refuse the
    options that say otherwise, naming ``flag``."""
    if layout != "baked":
        raise OptionError(f"{flag} kernels are fitted per wavelength; drop --layout {layout}")
    if prune or refit:
        raise OptionError(f"{flag} kernels are fitted, not pruned or refitted; drop "
                          "--prune/--refit")


def per_light_system(lens: Lens, path, direction_raw, wavelength_nm: float, degree: int,
                     target_px: float = 0.1, outputs=None) -> tuple[PolySystem, float]:
    """One pupil polynomial of ``path`` for a light of raw direction (dx, dy) and its
    validation max error (px)."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    system, log = fit_piecewise(lens, path, wavelength_nm, degree, target_px, direction=d,
                                outputs=outputs or _outputs(lens, path), max_pieces=1)
    return system.pieces[0], log.max_error_px


def _choose(lens: Lens, path, direction_raw, wavelength_nm: float, target_px: float,
            outputs, lowest: int = DEGREES[0]) -> PiecewiseSystem:
    """The path's kernel at one wavelength: the cheaper (FP operations per ray) of the
    lowest-degree single pupil polynomial (from ``lowest`` up) and the pupil pieces of degree
    :data:`PIECE_DEGREE` that meet the target, with its :data:`SAFETY` margin, on validation
    rays (the max over a few thousand rays underestimates the max over more). A single
    polynomial comes as one piece, so that its box serves the other wavelengths."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    options, tried = [], {}
    for degree in (g for g in DEGREES if g >= lowest):
        single, log = fit_piecewise(lens, path, wavelength_nm, degree, target_px, direction=d,
                                    outputs=outputs, max_pieces=1)
        tried[degree] = single.pieces[0]
        if log.max_error_px <= SAFETY * target_px:
            options.append(single)
            break
    # pieces cost at least one piece of PIECE_DEGREE and the run overhead: skip fitting them
    # when a single polynomial within the target is already as cheap
    if options and (options[0].pieces[0].degree <= PIECE_DEGREE or (
            PIECE_DEGREE in tried and flops_per_ray(options[0].pieces[0]) <= (
                flops_per_ray(tried[PIECE_DEGREE]) + PIECE_RUN_FLOPS))):
        return options[0]
    pieces, log = fit_piecewise(lens, path, wavelength_nm, PIECE_DEGREE, target_px,
                                direction=d, outputs=outputs)
    if log.max_error_px <= target_px or not options:
        options.append(pieces)
    return min(options, key=lambda o: flops_per_ray(_as_kernel(o)))


def _pupil_error_px(system, lens: Lens, path, wavelength_nm: float, direction) -> float:
    """Max error (px) of a pupil kernel on :data:`CHECK_RAYS` clipped landing rays of the
    light (``direction`` normalised) over the whole pupil, at ``wavelength_nm``."""
    data = box_samples(lens, path, wavelength_nm, -np.ones(2), np.ones(2), CHECK_RAYS,
                       CHECK_SEED, direction=direction)
    return float(sensor_errors_px(system, data, lens).max()) if data.count else 0.0


def _per_light_path(lens: Lens, path, direction_raw, wls: np.ndarray, target_px: float,
                    outputs) -> list:
    """One light's kernels of ``path`` at every wavelength, all of one structure: chosen at
    the middle wavelength, refitted at the others on the same partition (one piece for a
    single polynomial), each checked on its own rays. If a single polynomial misses the
    target at a wavelength the whole path moves up a degree; a wavelength whose pieces miss
    it is split anew at the same degree. "Misses" means a max above :data:`SAFETY` x the
    target."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    middle = float(wls[len(wls) // 2])
    lowest = DEGREES[0]
    while True:
        chosen = _choose(lens, path, direction_raw, middle, target_px, outputs, lowest)
        degree = chosen.pieces[0].degree
        systems, missed = [], False
        for wl in map(float, wls):
            system = chosen if wl == middle else refit_partition(chosen, lens, path, wl, d,
                                                                 outputs)
            if wl != middle and _pupil_error_px(system, lens, path, wl, d) > (
                    SAFETY * target_px):
                missed = True
                if chosen.n_pieces > 1:
                    system = fit_piecewise(lens, path, wl, degree, target_px, direction=d,
                                           outputs=outputs)[0]
            systems.append(system)
        higher = [g for g in DEGREES if g > degree]
        if not missed or chosen.n_pieces > 1 or not higher:
            return [_as_kernel(s) for s in systems]
        lowest = higher[0]


def per_light_kernels(lens: Lens, direction_raw, paths: list, wavelengths,
                      target_px: float = 0.1, jacobian: bool = False,
                      report=None, incidence: bool = False, on_path=None,
                      workers: int | None = None) -> dict:
    """The kernels of every path and wavelength for one light (see the module docstring;
    ``incidence`` adds the reflections' incidence cosines, fitted like the other outputs).

    ``report(done, total, label)`` is called after each path, ``on_path(systems)`` with
    each path's kernels (e.g. to start compiling them); paths are fitted in ``workers``
    processes (:func:`flaregen.workers.worker_count`)."""
    wls = tuple(map(float, wavelengths))
    jobs = [(lens, path, tuple(map(float, direction_raw)), wls, float(target_px), incidence)
            for path in paths]
    return _fitted(paths, len(wls), _per_light_job, jobs, jacobian, report, on_path, workers)


def piecewise_kernels(lens: Lens, paths: list, wavelengths, target_px: float = 0.1,
                      jacobian: bool = False, report=None, incidence: bool = False,
                      on_path=None, degrees=GENERAL_DEGREES,
                      max_pieces: int = GENERAL_MAX_PIECES, workers: int | None = None) -> dict:
    """The kernels of every path and wavelength over the whole domain: adaptive pieces over
    positions and directions (see the module docstring); warns of paths above the target.
    ``report``, ``on_path`` and ``workers`` as for :func:`per_light_kernels`."""
    wls = tuple(map(float, wavelengths))
    jobs = [(lens, path, wls, float(target_px), incidence, tuple(map(int, degrees)),
             int(max_pieces)) for path in paths]
    return _fitted(paths, len(wls), _pieces_job, jobs, jacobian, report, on_path, workers)


def _per_light_job(job) -> tuple[list, str | None]:
    """One path's per-light kernels (run in a worker): (systems, None); none if no ray of
    the path lands for this light."""
    lens, path, direction_raw, wls, target_px, incidence = job
    try:
        return _per_light_path(lens, path, direction_raw, np.asarray(wls), target_px,
                               _outputs(lens, path, incidence)), None
    except FitError:
        return [], None


def _pieces_job(job) -> tuple[list, str | None]:
    """One path's pieces over the whole domain at every wavelength (run in a worker), and
    a warning if they stay above the target."""
    lens, path, wls, target_px, incidence, degrees, max_pieces = job
    outputs = _outputs(lens, path, incidence)
    middle = wls[len(wls) // 2]
    try:
        chosen, error = _general_choice(lens, path, middle, target_px, outputs, degrees,
                                        max_pieces)
    except FitError:
        return [], None
    note = None
    if error > target_px:
        why = (f"the limit of {max_pieces} pieces" if chosen.n_pieces >= max_pieces
               else "no split of the worst piece lowered its error")
        note = (f"path {path_label(path)}: {chosen.n_pieces} piece(s) of degree "
                f"{chosen.pieces[0].degree} reach {error:.3g} px on validation rays, above "
                f"--target-px {target_px:g} ({why})")
    systems = [chosen if wl == middle else refit_partition(chosen, lens, path, wl, None,
                                                           outputs) for wl in wls]
    return [_as_kernel(s) for s in systems], note


def _general_choice(lens: Lens, path, wavelength_nm: float, target_px: float, outputs,
                    degrees, max_pieces: int) -> tuple[PiecewiseSystem, float]:
    """Pieces over the whole domain at each of ``degrees`` in turn (stopping at one piece
    within the target): the fewest FP operations per ray among those within the target,
    else the most accurate; with its validation max."""
    found = []
    for degree in degrees:
        system, log = fit_piecewise(lens, path, wavelength_nm, degree, target_px,
                                    outputs=outputs, max_pieces=max_pieces)
        found.append((system, log.max_error_px))
        if log.max_error_px <= target_px and system.n_pieces == 1:
            break
    within = [f for f in found if f[1] <= target_px]
    if within:
        return min(within, key=lambda f: flops_per_ray(_as_kernel(f[0])))
    return min(found, key=lambda f: f[1])


def _fitted(paths: list, n_wavelengths: int, job_fn, jobs: list, jacobian: bool, report,
            on_path, workers) -> dict:
    """Every path's kernels by ``job_fn(job)`` (one system per wavelength and a warning or
    None), fitted in worker processes, named in path order."""
    from ..workers import ordered_map  # multiprocessing: not for a render that fits nothing

    systems: dict = {}
    found = ordered_map(job_fn, jobs, workers, "per-path fit")
    for i, (path, (path_systems, note)) in enumerate(zip(paths, found, strict=True)):
        if note is not None:
            warnings.warn(FitWarning(note), stacklevel=3)
        names = [kernel_name(path, k) for k in range(n_wavelengths)] if path_systems else []
        for name, system in zip(names, path_systems, strict=True):
            if jacobian:
                system = (system.map_pieces(with_jacobian)
                          if isinstance(system, PiecewiseSystem) else with_jacobian(system))
            systems[name] = system
        if on_path is not None and names:
            on_path({name: systems[name] for name in names})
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
    route = fitted_route(settings, emitters)
    if route is None:
        return {}
    flag = "--per-light" if settings.per_light else "--piecewise"
    check_fitted_options(flag, settings.layout, settings.prune, settings.refit)
    if route == "pieces":
        return {"pieces": [float(settings.target_px), list(GENERAL_DEGREES),
                           GENERAL_MAX_PIECES, METHOD_VERSION]}
    if emitters.count != 1 or np.any(emitters.jitter):
        raise OptionError(f"{flag} per-light kernels need exactly one point light (--light "
                          f"TX,TY; several lights render one by one); got {emitters.count} "
                          f"emitter(s){' from an image' if np.any(emitters.jitter) else ''}")
    d = emitters.directions[0]
    return {"per_light": [float(d[0]).hex(), float(d[1]).hex(), float(settings.target_px),
                          list(DEGREES), PIECE_DEGREE, METHOD_VERSION]}
