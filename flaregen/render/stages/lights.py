"""Stage 4, the plan: a :class:`~.jobs.RenderSetup` and the lights' emitters in, a
:class:`PreparedRender` out (its :class:`~flaregen.render.plan.RenderPlan` checked). The
lights come from a source: None (the lens's default scene), point lights, an EXR path or an
(H, W, 3) array (:func:`scene_source`, :func:`scene_emitters`)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ...errors import OptionError
from ...lens.model import Lens
from ..default_source import default_scene_source
from ..images import read_exr
from ..plan import EMITTER_DTYPE, PROBE_DTYPE, IrisSpec, PrepassSpec, RenderPlan, SensorGrid
from ..scene import (
    Emitters,
    PointLight,
    clustered,
    emitters_from_image,
    emitters_from_lights,
    sample_counts,
)
from ..spectrum import rgb_to_spectra
from .jobs import RenderSetup
from .values import RenderSettings

__all__ = ["PreparedRender", "light_plan", "lights_text", "prepared_render", "scene_emitters",
           "scene_source"]


@dataclass(frozen=True, eq=False)
class PreparedRender:
    """Everything a render computes before the native call: the lens (coated, stopped), the
    kernel module, the checked plan, the paths and layer names, the emitters, the source,
    its description and the wavelengths (nm)."""

    lens: Lens
    settings: RenderSettings
    module: object
    plan: RenderPlan
    paths: list
    layer_names: list[str]
    emitters: Emitters
    source: object
    source_text: str
    wavelengths: np.ndarray


def scene_source(source, settings: RenderSettings) -> tuple[object, str | None, tuple | None]:
    """An image source (a plate: an EXR path is read), its name and its (width, height) in
    pixels, which the sensor takes the aspect of (:func:`~flaregen.lens.adjust.with_aspect`);
    other sources as they are, without a size. An explicit ``width`` and ``height`` must have
    the plate's aspect."""
    name = None
    if isinstance(source, str | os.PathLike):
        name, source = str(source), read_exr(source)
    if not (isinstance(source, np.ndarray) and source.ndim == 3 and min(source.shape[:2]) > 0):
        return source, name, None
    h, w = source.shape[:2]
    if settings.width and settings.height and abs(
            settings.width * h / (settings.height * w) - 1.0) > 0.02:
        raise OptionError(f"{name or 'the source'} is {w}x{h} pixels; --width "
                          f"{settings.width} --height {settings.height} have another "
                          f"aspect; accepted: a height of {round(settings.width * h / w)} "
                          "or no --height (the frame follows the plate)")
    return source, name, (w, h)


def lights_text(lights: list[PointLight]) -> str:
    """The description of point lights in a render's metadata."""
    return "; ".join(f"light {s.theta_x_deg:g},{s.theta_y_deg:g},{s.intensity:g}"
                     for s in lights)


def scene_emitters(lens: Lens, source, settings: RenderSettings,
                   name: str | None = None) -> tuple[Emitters, str]:
    """The emitters of ``source`` (as :func:`scene_source` returns it) and its description."""
    if source is None:
        source = default_scene_source(lens)
    if isinstance(source, PointLight):
        source = [source]
    if isinstance(source, list | tuple) and all(isinstance(s, PointLight) for s in source):
        return emitters_from_lights(lens, list(source)), lights_text(source)
    if isinstance(source, np.ndarray):
        return emitters_from_image(lens, source, settings.threshold,
                                   name or "source array"), name or "array"
    raise OptionError(f"source must be None, a PointLight (or list), an EXR path or an "
                      f"(H, W, 3) array; got {type(source).__name__}")


def _emitter_records(emitters: Emitters, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rec = np.zeros(emitters.count, dtype=EMITTER_DTYPE)
    rec["dx"], rec["dy"] = emitters.directions[:, 0], emitters.directions[:, 1]
    rec["jx"], rec["jy"] = emitters.jitter[:, 0], emitters.jitter[:, 1]
    rec["cos_in"], rec["group"], rec["samples"] = emitters.cos_in, emitters.group, counts
    probes = np.zeros(len(emitters.probes), dtype=PROBE_DTYPE)
    probes["dx"], probes["dy"] = emitters.probes[:, 0], emitters.probes[:, 1]
    probes["group"] = emitters.probes[:, 2].astype(np.int32)
    return rec, probes


def light_plan(setup: RenderSetup, emitters: Emitters, check_jobs: bool = True) -> RenderPlan:
    """The checked plan of ``setup`` lit by ``emitters`` (``check_jobs=False``: the setup's
    jobs and tables are not checked again, as a session does after its first frame)."""
    o, s, lens = setup.optics, setup.settings, setup.lens
    width = s.width or lens.sensor.width_px
    height = s.height or round(width * lens.sensor.height_px / lens.sensor.width_px)
    pixel_mm = lens.sensor.width_mm / width
    weights, inverse = setup.channel_weights, setup.spectra_of_rgb
    stop = lens.stop_index
    records, probes = _emitter_records(emitters, sample_counts(emitters, s.samples))
    spectra = rgb_to_spectra(emitters.rgb, weights, inverse)
    if s.method == "auto" and np.any(emitters.jitter) and setup.method != "splat":
        # an image source whose ghosts are rasterised: its pixels are splatted (the primary
        # image), its ghosts rasterised per block of pixels
        blocks = clustered(emitters, s.cluster_px)
        extra, _ = _emitter_records(blocks, np.zeros(blocks.count, dtype=np.int64))
        records["role"], extra["role"] = 1, 2
        records = np.concatenate([records, extra])
        spectra = np.vstack([spectra, rgb_to_spectra(blocks.rgb, weights, inverse)])
    plan = RenderPlan(
        grid=SensorGrid(width, height, pixel_mm),
        iris=IrisSpec(s.blades, math.radians(s.iris_rotation_deg),
                      lens.surfaces[stop].semi_aperture if stop is not None
                      else lens.entrance_radius, stop is not None),
        domain_radius=lens.domain_radius, aperture_area=math.pi * o.full_aperture**2,
        jobs=setup.jobs, emitters=records, probes=probes,
        spectra=np.ascontiguousarray(spectra),
        rgb=np.ascontiguousarray(weights), n_paths=len(setup.paths), method=setup.method,
        prepass=PrepassSpec(coarse_margin_mm=0.5 * width * pixel_mm,
                            fine_margin_mm=4.0 * pixel_mm,
                            restrict_pupil=s.restrict_pupil),
        raster=s.raster, lambert=s.lambert, seed=s.seed,
        threads=s.threads or os.cpu_count() or 1, packet=s.packet,
        n_layers=len(setup.layer_names),
        reflectance=None if setup.tables is None else setup.tables.table,
        texture=setup.texture)
    plan.check(setup.kernel_shapes, jobs=check_jobs)
    return plan


def prepared_render(setup: RenderSetup, emitters: Emitters, source, source_text: str,
                    check_jobs: bool = True) -> PreparedRender:
    """``setup`` lit by ``emitters`` (of ``source``, described as ``source_text``)."""
    return PreparedRender(setup.lens, setup.settings, setup.module,
                          light_plan(setup, emitters, check_jobs), setup.paths,
                          setup.layer_names, emitters, source, source_text,
                          setup.optics.wavelengths)
