"""The kernel set of a whole lens: one PolySystem per (path, wavelength) or per path.

Takes a lens and the render's choices (degree, bounces, wavelengths, passes, layout); returns an
ordered ``{kernel name: PolySystem}`` that :func:`flaregen.generate` / :func:`flaregen.compile`
turn into a module and the renderer calls. Names: ``p`` for the primary path, ``g2_0`` for ghost
(2, 0), then ``_w03`` for the fourth wavelength in the baked layout (``layout="baked"``, one
kernel per path and wavelength) or nothing when the wavelength is the kernels' fifth input
(``layout="spectral"``, one kernel per path).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .domain import SPECTRAL_RANGE_NM
from .errors import OptionError
from .ghosts import enumerate_ghosts
from .lens.model import Lens
from .passes import apply_passes
from .path import path_name, reflections_of
from .poly.system import PolySystem
from .poly.transfer import ghost_system
from .vignetting import clipping_events

__all__ = ["LAYOUTS", "lens_kernels", "render_wavelengths"]

LAYOUTS = ("baked", "spectral")


def render_wavelengths(count: int, lo: float = SPECTRAL_RANGE_NM[0],
                       hi: float = SPECTRAL_RANGE_NM[1]) -> np.ndarray:
    """``count`` wavelengths evenly over [lo, hi] (550 nm alone for one), as the seed did."""
    if not isinstance(count, int | np.integer) or count < 1:
        raise OptionError(f"the number of wavelengths must be a positive integer, got {count!r}")
    if count == 1:
        return np.array([550.0])
    return np.linspace(lo, hi, int(count))


def lens_kernels(lens: Lens, degree: int = 3, bounces: Sequence[int] = (2,),
                 wavelengths: int | Sequence[float] = 12, form: str = "horner",
                 prune: Sequence[str] | None = None, layout: str = "baked",
                 primary: bool = True, ghosts: Sequence | None = None,
                 rims: bool = True) -> dict[str, PolySystem]:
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
        rims: add the squared hit radius at the rims that vignette each path
            (:func:`flaregen.vignetting.clipping_events`), so renders clip there too.
    """
    del form  # the form is chosen when generating code; kept in the signature for callers
    if layout not in LAYOUTS:
        raise OptionError(f"unknown layout {layout!r}; accepted: {', '.join(LAYOUTS)}")
    wls = (render_wavelengths(wavelengths) if isinstance(wavelengths, int | np.integer)
           else np.asarray(wavelengths, dtype=float))
    paths: list = [None] if primary else []
    if ghosts is not None:
        paths.extend(reflections_of(g) for g in ghosts)
    else:
        for b in bounces:
            paths.extend(g.reflections for g in enumerate_ghosts(lens, b))
    systems: dict[str, PolySystem] = {}
    for path in paths:
        clipped = clipping_events(lens, path) if rims else ()
        if layout == "spectral":
            systems[path_name(path)] = _processed(lens, path, degree, None, prune, clipped)
            continue
        for k, wl in enumerate(wls):
            systems[f"{path_name(path)}_w{k:02d}"] = _processed(lens, path, degree, float(wl),
                                                                prune, clipped)
    return systems


def _processed(lens, path, degree, wavelength, prune, rims) -> PolySystem:
    system = ghost_system(lens, path, degree, wavelength, rims=rims)
    if not prune:
        return system
    specs = [prune] if isinstance(prune, str) else list(prune)
    return apply_passes(system, specs, lens=lens)
