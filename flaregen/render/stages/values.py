"""A render's input and output values: :class:`RenderSettings` (every choice of a render,
checked by :func:`checked` at the entry point) and :class:`RenderResult` (the image, its
layers, metadata and statistics)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace

import numpy as np

from ...errors import OptionError
from ...settings import OPTIONS, check_values, kernel_passes
from .. import output
from ..images import encode_png
from ..plan import RasterSpec

__all__ = ["RenderResult", "RenderSettings", "checked"]


def _default(name: str):
    return OPTIONS[name].default


@dataclass(frozen=True)
class RenderSettings:
    """Everything a render can be asked for; defaults and help come from
    :data:`flaregen.settings.OPTIONS` (the CLI's flags are the same table)."""

    width: int | None = _default("width")
    height: int | None = _default("height")
    wavelengths: int = _default("wavelengths")
    bounces: tuple[int, ...] = _default("bounces")
    degree: int = _default("degree")
    form: str = _default("form")
    dtype: str = _default("dtype")
    samples: int = _default("samples")
    blades: int = _default("blades")
    iris_rotation_deg: float = _default("iris_rotation_deg")
    ghosts_only: bool = _default("ghosts_only")
    exact: bool = _default("exact")
    prune: tuple[str, ...] = _default("prune")
    refit: bool = _default("refit")
    layout: str = _default("layout")
    threads: int | None = _default("threads")
    seed: int = _default("seed")
    threshold: float = _default("threshold")
    method: str = _default("method")
    layers: int = _default("layers")
    select: str = _default("select")
    starburst: float = _default("starburst")
    fstop: float | None = _default("fstop")
    focus: float | None = _default("focus")
    coating: str | None = _default("coating")
    fresnel: str = _default("fresnel")
    iris_texture: str | None = _default("iris_texture")
    dust: int = _default("dust")
    per_light: bool = _default("per_light")
    piecewise: bool = _default("piecewise")
    target_px: float = _default("target_px")
    ghosts: tuple[tuple[int, ...], ...] | None = None  # explicit paths instead of bounces
    raster: RasterSpec = field(default_factory=RasterSpec)  # quadtree limits (API only)
    lambert: bool = True
    restrict_pupil: bool = True
    gamut_fix: bool = True
    packet: int = 256
    cluster_px: int = 4  # image sources: rasterise ghosts per block of N x N source pixels

    def __repr__(self) -> str:
        changed = [f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
                   if f.repr and getattr(self, f.name) != (
                       f.default if f.default is not dataclasses.MISSING else f.default_factory())]
        text = ", ".join(changed)
        return f"RenderSettings({text if len(text) < 170 else text[:166] + ', ...'})"

    def validated(self) -> RenderSettings:
        check_values({f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                      if f.name in OPTIONS})
        if isinstance(self.packet, bool) or not isinstance(self.packet, int) or self.packet < 1:
            raise OptionError(f"packet must be a positive integer, got {self.packet!r}")
        if any(p.strip().lower().startswith("bake") for p in self.prune):
            raise OptionError("bake is not a render pass: it removes a kernel input the "
                              "renderer drives (use --wavelengths or --layout instead)")
        return self

    @property
    def passes(self) -> list[str]:
        return kernel_passes(self.prune, self.refit)


def checked(settings: RenderSettings | None, options: dict) -> RenderSettings:
    """``settings`` (default: the defaults) with the keyword ``options`` applied, validated:
    what an entry point passes to the stages, which check nothing again."""
    settings = settings or RenderSettings()
    if options:
        unknown = set(options) - set(RenderSettings.__dataclass_fields__)
        if unknown:
            raise OptionError(f"unknown render option(s) {sorted(unknown)}")
        settings = replace(settings, **options)
    return settings.validated()


@dataclass(frozen=True, repr=False)
class RenderResult:
    """The image (the sum of its layers), the named layers, metadata and statistics.

    :meth:`save` writes what ``flaregen render`` writes; in a notebook the result shows as
    its preview (:meth:`preview`)."""

    image: np.ndarray
    metadata: dict
    stats: dict = field(default_factory=dict)
    layers: dict[str, np.ndarray] = field(default_factory=dict)
    ghost_image: np.ndarray | None = None  # every ghost, without the primary image

    def save(self, path, png=True, **options):
        """Write the EXR and its PNG preview as the CLI does; ``options``: half, compression,
        colorspace, exposure (EV of the stored pixels), scale, metadata (see
        :func:`flaregen.render.output.save_render`). Returns a ``SavedRender``."""
        return output.save_render(self, path, png, **options)

    def preview(self, exposure_ev: float | None = None) -> np.ndarray:
        """The 8-bit sRGB preview (EV of the power; default automatic)."""
        return output.preview(self, exposure_ev)

    def _repr_png_(self) -> bytes:
        return encode_png(self.preview())

    def __repr__(self) -> str:
        h, w = self.image.shape[:2]
        paths = len(self.metadata.get("paths", "").split(";"))
        layers = f", {len(self.layers)} layers" if self.layers else ""
        seconds = self.stats.get("wall_seconds")
        took = f", {seconds:.2f} s" if seconds is not None else ""
        return (f"RenderResult({w}x{h}, {str(self.metadata.get('lens', '?'))[:40]}, "
                f"{paths} paths{layers}{took})")
