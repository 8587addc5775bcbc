"""Stage 1, optics and paths: checked settings and a lens (a Lens, name or path) in,
:class:`Optics` out: the lens as the render sees it, the lens its kernels are built for, the
paths a render draws and its wavelengths (computed here, once per render)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...errors import OptionError
from ...kernels import lens_paths, ranking_candidates, render_wavelengths
from ...lens import load_lens
from ...lens.adjust import kernel_lens, with_aspect, with_fstop
from ...lens.coating import coating_from_text, mixed_coatings
from ...lens.model import Lens
from .values import RenderSettings

__all__ = ["Optics", "render_paths", "scene_lenses", "scene_optics", "with_coating"]


@dataclass(frozen=True, eq=False)
class Optics:
    """The lens of a render (coated, focused, stopped, with a plate's aspect), the lens its
    kernels serve (the same at full aperture), the entrance radius of the lens file's full
    aperture (a light's power enters that disc), the paths (None: the primary path) and the
    wavelengths in nm (read-only), under ``settings`` (checked)."""

    settings: RenderSettings
    lens: Lens
    kernel_lens: Lens
    full_aperture: float
    paths: list
    wavelengths: np.ndarray


def with_coating(lens: Lens, coating: str | None) -> Lens:
    """``lens`` with every surface coated as ``coating`` says (``mixed``: quarter-wave MgF2
    tuned to a different wavelength surface by surface); None keeps the lens's own."""
    if coating is None:
        return lens
    if coating.strip().lower() == "mixed":
        films = mixed_coatings(len(lens.surfaces))
    else:
        films = (coating_from_text(coating),) * len(lens.surfaces)
    return replace(lens, surfaces=tuple(replace(s, coating=c)
                                        for s, c in zip(lens.surfaces, films, strict=True)))


def scene_lenses(lens, settings: RenderSettings, lenient: bool = False,
                 plate_size: tuple | None = None) -> tuple[Lens, Lens, float]:
    """The lens as the render sees it (coated as ``settings.coating`` says, focused, stopped
    to ``settings.fstop``), the lens its kernels are built for (full aperture), and the
    entrance radius of the lens file's full aperture (a light's power enters that disc).
    ``plate_size``: an image source's (width, height), whose aspect the sensor takes."""
    lens = with_coating(load_lens(lens, lenient=lenient), settings.coating)
    optics = kernel_lens(lens, settings.focus)  # the kernels serve every f-number
    if plate_size is not None:
        optics = with_aspect(optics, *plate_size)
    stopped = optics if settings.fstop is None else with_fstop(optics, settings.fstop)
    return stopped, optics, lens.entrance_radius


def render_paths(lens: Lens, settings: RenderSettings) -> list:
    """The paths a render draws (None: the primary path); refuses an empty set."""
    paths = lens_paths(lens, not settings.ghosts_only, settings.bounces, settings.ghosts,
                       ranking_candidates(settings.select))
    if not paths:
        raise OptionError("nothing to render: no ghost paths and --ghosts-only")
    return paths


def scene_optics(lens, settings: RenderSettings, lenient: bool = False,
                 plate_size: tuple | None = None) -> Optics:
    """The optics of a render of ``lens`` with the checked ``settings`` (see
    :func:`scene_lenses` for ``plate_size``)."""
    stopped, optics, full_aperture = scene_lenses(lens, settings, lenient, plate_size)
    wavelengths = render_wavelengths(settings.wavelengths)
    wavelengths.setflags(write=False)
    return Optics(settings, stopped, optics, full_aperture, render_paths(stopped, settings),
                  wavelengths)
