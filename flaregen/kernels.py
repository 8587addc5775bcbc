"""The kernel set of a whole lens: one PolySystem per (path, wavelength) or per path.

Takes a lens and the render's choices (degree, bounces, wavelengths, passes, layout); returns an
ordered ``{kernel name: PolySystem}`` that :func:`flaregen.generate` / :func:`flaregen.compile`
turn into a module and the renderer calls. Names: ``p`` for the primary path, ``g2_0`` for ghost
(2, 0), then ``_w03`` for the fourth wavelength in the baked layout (``layout="baked"``, one
kernel per path and wavelength) or nothing when the wavelength is the kernels' fifth input
(``layout="spectral"``, one kernel per path).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence

import numpy as np

from .domain import SPECTRAL_RANGE_NM
from .errors import OptionError
from .ghosts import enumerate_ghosts
from .lens.model import Lens
from .passes import apply_passes
from .path import path_events, path_name, reflection_events, reflections_of
from .poly.jacobian import with_jacobian
from .poly.system import PolySystem
from .poly.transfer import ghost_system, ghost_systems
from .vignetting import clipping_events

__all__ = ["LAYOUTS", "SELECTIONS", "kernel_name", "lens_kernels", "lens_paths",
           "ranking_candidates", "render_wavelengths", "select_ghosts", "selection"]

LAYOUTS = ("baked", "spectral")


def render_wavelengths(count: int, lo: float = SPECTRAL_RANGE_NM[0],
                       hi: float = SPECTRAL_RANGE_NM[1]) -> np.ndarray:
    """``count`` wavelengths evenly over [lo, hi] (550 nm alone for one), as the seed did."""
    if not isinstance(count, int | np.integer) or count < 1:
        raise OptionError(f"the number of wavelengths must be a positive integer, got {count!r}")
    if count == 1:
        return np.array([550.0])
    return np.linspace(lo, hi, int(count))


def lens_paths(lens: Lens, primary: bool = True, bounces: Sequence[int] = (2,),
               ghosts: Sequence | None = None, select: str = "all") -> list:
    """The paths of a render, in order: the primary path (``None``) if asked for, then the
    explicit ``ghosts`` (validated; a ``select`` that names ghosts, such as ``10,8``, names
    them too) or the ghosts of the ``bounces`` families that ``select`` keeps (see
    :func:`select_ghosts`). The one place paths are enumerated."""
    from .path import validate_reflections

    paths: list = [None] if primary else []
    word, named = selection(select)
    if ghosts is None and word == "ghosts":
        ghosts = named
    if ghosts is not None:
        paths.extend(validate_reflections(lens, reflections_of(g)) for g in ghosts)
        return paths
    found = [g.reflections for b in bounces for g in enumerate_ghosts(lens, b)]
    return paths + select_ghosts(lens, found, select)


SELECTIONS = ("all, top:N (the N brightest ghosts, N >= 1), min:X (ghosts at least X times "
              "as bright as the brightest, 0 < X <= 1) or ghosts by their surfaces, e.g. 10,8 "
              "or '10,8 4,2'")
SHORTLIST = 64  # ghosts a top:N / min:X ranking renders at least (the Fresnel brightest)


def selection(select: str) -> tuple[str, object]:
    """A ghost selection parsed: ``("all", None)``, ``("top", N)``, ``("min", X)`` or
    ``("ghosts", [reflection tuples])`` (ghosts separated by spaces or semicolons)."""
    from .errors import OptionError

    text = select.strip().lower() if isinstance(select, str) else ""
    word, _, value = text.partition(":")
    if word == "all" and not value:
        return "all", None
    if word in ("top", "min"):
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if (word == "top" and 1 <= number < math.inf and number == int(number)) or (
                word == "min" and 0 < number <= 1):
            return word, int(number) if word == "top" else number
    elif text and ":" not in text:
        tokens = text.replace(";", " ").split()
        try:
            named = [tuple(int(v) for v in t.strip("()").split(",")) for t in tokens]
        except ValueError:
            named = []
        if named and all(len(g) >= 2 for g in named):
            return "ghosts", named
    raise OptionError(f"ghost selection {select!r}: accepted are {SELECTIONS}")


def ranking_candidates(select: str) -> str:
    """The ghosts a ranking render sees for ``select``: for top:N the max(4 N,
    :data:`SHORTLIST`) brightest by their Fresnel estimate, for min:X the
    :data:`SHORTLIST` brightest (the ranking render then keeps those that reach the sensor
    brightest); any other selection as it is."""
    word, value = selection(select)
    if word == "top":
        return f"top:{max(4 * value, SHORTLIST)}"
    return f"top:{SHORTLIST}" if word == "min" else select


def select_ghosts(lens: Lens, ghosts: list, select: str) -> list:
    """``all``; ``top:N``, the N brightest; or ``min:X``, those at least X times as bright as
    the brightest, by the Fresnel estimate of :func:`flaregen.ghosts.path_transmission`: the
    product of the reflectances at the ghost's bounces and the transmittances of every other
    interface it crosses, at normal incidence, at 550 nm, with the lens's coatings (it does
    not count vignetting or how much of the ghost reaches the sensor; a render ranks them by
    that, :mod:`flaregen.render.ranking`). Ghosts named by their surfaces are those of
    ``ghosts`` among them. The kept ghosts stay in enumeration order."""
    from .ghosts import path_transmission

    word, value = selection(select)
    if word == "all":
        return list(ghosts)
    if word == "ghosts":
        named = set(value)
        return [g for g in ghosts if tuple(g) in named]
    brightness = {g: float(path_transmission(lens, g, 550.0)) for g in ghosts}
    if word == "top":
        kept = set(sorted(ghosts, key=lambda g: -brightness[g])[:value])
    else:
        top = max(brightness.values(), default=0.0)
        kept = {g for g in ghosts if brightness[g] >= value * top}
    return [g for g in ghosts if g in kept]


def kernel_name(path, wavelength_index: int | None) -> str:
    """``g2_0_w03``: the kernel of a path at the render's fourth wavelength (``None``: the
    spectral layout's one kernel per path, ``g2_0``)."""
    base = path_name(path)
    return base if wavelength_index is None else f"{base}_w{wavelength_index:02d}"


def lens_kernels(lens: Lens, degree: int = 3, bounces: Sequence[int] = (2,),
                 wavelengths: int | Sequence[float] = 12, form: str = "horner",
                 prune: Sequence[str] | None = None, layout: str = "baked",
                 primary: bool = True, ghosts: Sequence | None = None,
                 rims: bool = True, jacobian: bool = False, incidence: bool = False, *,
                 on_path: Callable[[dict[str, PolySystem]], None] | None = None,
                 refit_workers: int | None = None, refit_cache=None,
                 stage: Callable[[str, str], None] | None = None) -> dict[str, PolySystem]:
    """The systems the renderer needs for ``lens``.

    Args:
        degree: polynomial degree.
        bounces: which ghost families (2 and/or 4 reflections).
        wavelengths: a count (spread over 440-660 nm) or explicit wavelengths in nm.
        form: recorded for the caller's convenience; lowering happens in ``generate``.
        prune: pass specs applied to every system, e.g. ``["budget:0.25px", "refit"]``.
        layout: ``baked`` (a kernel per path and wavelength) or ``spectral`` (lambda input).
        primary: include the primary path (the light's own image).
        ghosts: explicit reflection tuples instead of ``bounces``.
        rims: add the squared hit radius at the rims that vignette each path, as many for
            every path of a stop-crossing count (:func:`shared_rim_counts`), so renders clip
            there too.
        jacobian: add the Jacobian outputs (:func:`flaregen.poly.jacobian.with_jacobian`),
            which the raster renderer needs.
        incidence: add the incidence cosine at each reflection of a ghost (``cos{e}``),
            which angle-dependent coatings need.
        on_path: called with each path's finished kernels as soon as they are ready (in
            path order), e.g. to start compiling their unit while later paths derive.
        refit_workers: worker processes for refits (default 2; 1 refits in this process).
        refit_cache: the cache folder of refit results (default: the build cache's);
            False to refit without caching.
        stage: ``stage(name, detail)`` is called as each step starts (``derive``,
            ``refit``), for a progress display.

    The kernels of one path share one exponent structure across wavelengths (the union of
    the terms pruning keeps at each), so they share one compiled unit. Refits run after
    pruning, one job per path (:mod:`flaregen.passes.refit_jobs`: cached, in parallel over
    paths, a joint refit over a path's wavelengths), while the later paths derive.
    """
    from .passes.refit_jobs import RefitJob, RefitRunner

    del form  # the form is chosen when generating code; kept in the signature for callers
    if layout not in LAYOUTS:
        raise OptionError(f"unknown layout {layout!r}; accepted: {', '.join(LAYOUTS)}")
    wls = (render_wavelengths(wavelengths) if isinstance(wavelengths, int | np.integer)
           else np.asarray(wavelengths, dtype=float))
    specs = [] if not prune else [prune] if isinstance(prune, str) else list(prune)
    shaping, refits = _split_refits(specs)
    note = stage or (lambda name, detail: None)

    def finish(per_path: dict[str, PolySystem]) -> dict[str, PolySystem]:
        done = {k: with_jacobian(s) if jacobian else s for k, s in per_path.items()}
        if on_path is not None:
            on_path(done)
        return done

    systems: dict[str, PolySystem] = {}
    pending = []
    runner = RefitRunner(refit_cache, refit_workers) if refits else contextlib.nullcontext()
    paths = lens_paths(lens, primary, bounces, ghosts)
    rim_sets = shared_rim_counts(lens, paths) if rims else {path: () for path in paths}
    with runner:
        for path in paths:
            note("derive", path_name(path))
            clipped = rim_sets[path]
            cosines = reflection_events(lens, path) if incidence else ()
            if layout == "spectral":
                per_path = {kernel_name(path, None): ghost_system(lens, path, degree, None,
                                                                  clipped, cosines)}
            else:
                per_path = {kernel_name(path, k): system for k, system in enumerate(
                    ghost_systems(lens, path, degree, wls, clipped, cosines))}
            shaped = _shared_structure(per_path, shaping, lens, unite=bool(refits))
            if refits:
                pending.append(runner.submit(RefitJob(tuple(shaped), tuple(shaped.values()),
                                                      tuple(refits))))
            else:
                systems.update(finish(shaped))
        for job in pending:
            note("refit", path_name(job.job.systems[0].info.ghost))
            systems.update(finish(dict(zip(job.job.names, job.result(), strict=True))))
    return systems


def shared_rim_counts(lens: Lens, paths: list) -> dict:
    """Each path's rims (:func:`flaregen.vignetting.clipping_events`), as many for every path
    that crosses the stop as often: the paths of one class have outputs of one shape, so
    their kernels share a compiled unit (a few units instead of one per rim count)."""
    stop = lens.stop_index
    crossings = {p: sum(1 for ev in path_events(lens, p) if ev.surface == stop) for p in paths}
    counts: dict[int, int] = {}
    for p in paths:
        counts[crossings[p]] = max(counts.get(crossings[p], 0), len(clipping_events(lens, p)))
    return {p: clipping_events(lens, p, count=counts[crossings[p]]) for p in paths}


def _split_refits(specs: list) -> tuple[list, list]:
    """The pass specs up to the last non-refit pass, and the refits after it."""
    names = [str(s).split(":", 1)[0].strip().lower() for s in specs]
    cut = max((i + 1 for i, n in enumerate(names) if n != "refit"), default=0)
    return specs[:cut], specs[cut:]


def _shared_structure(systems: dict[str, PolySystem], specs: list, lens,
                      unite: bool = False) -> dict:
    """Apply the (pruning) passes to every system of one path, giving them one structure:
    the passes run per system and their kept terms are united (a term one system drops
    takes its pruned-away coefficient back from that system's unpruned form). Without
    passes the systems are returned as they are, unless ``unite`` asks for one structure."""
    if not specs and not unite:
        return systems
    pruned = {k: apply_passes(s, specs, lens=lens) for k, s in systems.items()}
    united = _united(list(pruned.values()))
    return {k: _restricted(pruned[k], united, fill=_restricted(systems[k], united))
            for k in systems}


def _united(systems: list[PolySystem]) -> list[set]:
    return [set().union(*(map(tuple, s.exponents[k].tolist()) for s in systems))
            for k in range(systems[0].n_outputs)]


def _restricted(system: PolySystem, terms: list[set], fill: PolySystem | None = None):
    """``system`` keeping exactly the exponent rows in ``terms`` per output; rows it lacks
    take their coefficient from ``fill`` (0 where ``fill`` has none either)."""
    exps, coefs = [], []
    for k, keep in enumerate(terms):
        have = dict(zip(map(tuple, system.exponents[k].tolist()), system.coefficients[k],
                        strict=True))
        extra = {} if fill is None else dict(zip(map(tuple, fill.exponents[k].tolist()),
                                                 fill.coefficients[k], strict=True))
        rows = sorted(keep)
        exps.append(np.array(rows, dtype=np.int64).reshape(len(rows), system.n_inputs))
        coefs.append(np.array([have.get(r, extra.get(r, 0.0)) for r in rows]))
    return system.with_terms(exps, coefs, "structure:union")
