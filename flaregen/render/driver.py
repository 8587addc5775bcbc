"""The render driver: lens + light sources + settings in, HDR flare layers out.

Stages (each a call): kernels (:func:`flaregen.lens_kernels`, compiled and cached under
the lens's optical content), emitters (:mod:`.scene`), the typed render plan
(:mod:`.plan`: one job per path and wavelength with its kernel's output columns, Fresnel
transmission and layer), the native renderer (``cpp_runtime/fg_render.hpp``: pupil
pre-pass, then the raster or splat method, both cores), then the seed's gamut fix per layer.
With ``exact=True`` the same renderer runs the exact tracer natively instead of the kernels
(for validation; no kernel is built).

Image frame: columns along sensor +x, rows downwards along sensor -y; the image spans the
sensor's width (``width`` pixels) and ``height`` pixels of the same pitch. Pixel values are
the light's power deposited per pixel (times the Lambert cosine of the arriving ray, the
seed's term, unless ``lambert=False``), with a light's power entering the lens's full
aperture (its entrance disc as the lens file gives it) equal to its intensity (RGB) times
cos(theta_in): rays are drawn from the whole domain disc (``Lens.domain_radius``, every ray
that can cross the front element) at that power per unit area, and the stop and rims clip
them, so stopping down (``fstop``) only makes the stop smaller.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .._version import __version__
from ..errors import OptionError
from ..fitting.perlight import fitted_route
from ..ghosts import path_transmission
from ..kernels import (
    kernel_name,
    lens_kernels,
    lens_paths,
    ranking_candidates,
    render_wavelengths,
    selection,
)
from ..lens import load_lens
from ..lens.adjust import kernel_lens, pupil_radius, with_aspect, with_fstop
from ..lens.coating import coating_from_text, mixed_coatings
from ..lens.identity import optical_key
from ..lens.model import Lens
from ..outputs import OutputSpec, Role, render_outputs
from ..path import path_events
from ..progress import Progress, StageProgress
from ..settings import OPTIONS, kernel_passes
from ..trace import trace
from .array_cache import cached_array
from .exact import exact_outputs, exact_spec
from .plan import (
    EMITTER_DTYPE,
    METHODS,
    PROBE_DTYPE,
    IrisSpec,
    PrepassSpec,
    RasterSpec,
    RenderPlan,
    SensorGrid,
    empty_jobs,
)
from .reflectance import ReflectanceTables, reflectance_tables
from .scene import (
    Emitters,
    PointLight,
    clustered,
    emitters_from_image,
    emitters_from_lights,
    sample_counts,
)
from .spectrum import channel_weights, gamut_fix, rgb_to_spectra
from .starburst import place, sensor_to_pixel, starburst
from .texture import iris_texture

__all__ = ["PreparedRender", "RenderResult", "RenderSettings", "RenderSetup", "assemble",
           "finish_pass", "light_plan", "prepare_render", "prepare_setup", "ranked_passes",
           "ranked_render", "render_image", "render_paths", "render_scene", "run_native",
           "scene_lenses"]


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
        from ..settings import check_values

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
        from .output import save_render
        return save_render(self, path, png, **options)

    def preview(self, exposure_ev: float | None = None) -> np.ndarray:
        """The 8-bit sRGB preview (EV of the power; default automatic)."""
        from .output import preview
        return preview(self, exposure_ev)

    def _repr_png_(self) -> bytes:
        from .images import encode_png
        return encode_png(self.preview())

    def __repr__(self) -> str:
        h, w = self.image.shape[:2]
        paths = len(self.metadata.get("paths", "").split(";"))
        layers = f", {len(self.layers)} layers" if self.layers else ""
        seconds = self.stats.get("wall_seconds")
        took = f", {seconds:.2f} s" if seconds is not None else ""
        return (f"RenderResult({w}x{h}, {str(self.metadata.get('lens', '?'))[:40]}, "
                f"{paths} paths{layers}{took})")


def _with_coating(lens: Lens, coating: str | None) -> Lens:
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


def _module(lens: Lens, settings: RenderSettings, paths: list, jacobian: bool, progress: bool,
            emitters: Emitters):
    """The kernel module of this render, looked up by the lens's optical content (a renamed,
    re-described or re-coated lens hits the cache) and the kernel choices (angle-dependent
    coatings add the incidence cosines of the ghosts' reflections; with ``per_light``, the
    light's direction: :mod:`flaregen.fitting.perlight`). An exact render gets a module without
    kernels: the exact tracer serves every job, so nothing is derived or compiled."""
    from ..build import build_recipe, no_kernels
    from ..build.autoform import resolve_forms

    if settings.exact:
        return no_kernels()
    from ..codegen import generate
    from ..fitting.perlight import fitted_recipe

    ghosts = [p for p in paths if p is not None]
    recipe = {"optics": optical_key(lens), "degree": settings.degree,
              "wavelengths": settings.wavelengths, "passes": settings.passes,
              "layout": settings.layout, "paths": repr(paths), "form": settings.form,
              "dtype": settings.dtype, "jacobian": jacobian,
              **fitted_recipe(settings, emitters)}
    route = fitted_route(settings, emitters)
    incidence = settings.fresnel == "angle"
    if incidence:  # (absent when off, so that recipes made before the option still match)
        recipe["incidence"] = True

    def sources(pipe):  # units compile as their paths are derived (build.pipeline)
        def fitted(done, total, label):
            pipe.stage("derive", f"fitted {label}")

        def ready(systems):
            pipe.kernels_ready(systems, settings.form, settings.dtype)

        wls = render_wavelengths(settings.wavelengths)
        if route == "per-light":
            from ..fitting.perlight import per_light_kernels
            systems = per_light_kernels(lens, emitters.directions[0], paths, wls,
                                        settings.target_px, jacobian, report=fitted,
                                        incidence=incidence, on_path=ready)
        elif route == "pieces":
            from ..fitting.perlight import piecewise_kernels
            systems = piecewise_kernels(lens, paths, wls, settings.target_px, jacobian,
                                        report=fitted, incidence=incidence, on_path=ready)
        else:
            systems = lens_kernels(lens, degree=settings.degree,
                                   wavelengths=settings.wavelengths, prune=settings.passes,
                                   layout=settings.layout, primary=None in paths,
                                   ghosts=ghosts, jacobian=jacobian, incidence=incidence,
                                   on_path=lambda s: pipe.kernels_ready(s, settings.form,
                                                                        settings.dtype),
                                   stage=pipe.stage)
        forms, _ = resolve_forms(systems, settings.form, settings.dtype,
                                 say=lambda text: pipe.stage("generate", text))
        pipe.stage("generate", f"{len(systems)} kernels")
        return generate(systems, form=forms, dtype=settings.dtype)

    with StageProgress("build", len(paths), enabled=progress) as bar:
        return build_recipe(recipe, sources, stage=bar.stage, pipelined=True)


def _layer_names(paths: list, order: list, count: int) -> tuple[list[str], list[int]]:
    """Layer names and each path's layer: ``primary``, then the first ``count`` ghosts of
    ``order`` (brightest first) that ``paths`` holds, then ``rest``; with count 0 just
    ``primary`` and ``ghosts``."""
    ghosts = [p for p in paths if p is not None]
    names = ["primary"]
    chosen: dict = {}
    if count > 0:
        present = set(ghosts)
        for g in [g for g in order if g in present][:count]:
            chosen[g] = len(names)
            names.append("ghost_" + "_".join(map(str, g)))
    rest = [g for g in ghosts if g not in chosen]
    if rest:
        names.append("rest" if count > 0 else "ghosts")
    layer = [0 if p is None else chosen.get(p, len(names) - 1) for p in paths]
    return names, layer


def _fresnel_order(lens: Lens, paths: list) -> list:
    """The ghosts of ``paths`` by their Fresnel estimate, brightest first (the fallback
    order of layers when no ranking render ran)."""
    ghosts = [p for p in paths if p is not None]
    return sorted(ghosts, key=lambda g: -path_transmission(lens, g, 550.0))


def ranked_render(prepared: PreparedRender, order: list, keep: list | None = None,
                  count: int = 0) -> PreparedRender:
    """``prepared`` with its ghosts restricted to ``keep`` (None: all) and its layers named
    from ``order`` (the ghosts brightest first, e.g. :class:`~.ranking.GhostRanking` paths):
    the primary image, the ``count`` brightest, the rest."""
    p = prepared
    kept = set(p.paths if keep is None else keep)
    new_paths = [q for q in p.paths if q is None or q in kept]
    index = {q: i for i, q in enumerate(new_paths)}
    old_to_new = np.array([index.get(q, -1) for q in p.paths])
    jobs = p.plan.jobs[old_to_new[p.plan.jobs["path_id"]] >= 0].copy()
    jobs["path_id"] = old_to_new[jobs["path_id"]]
    names, layer_of = _layer_names(new_paths, order, count)
    jobs["layer"] = np.array(layer_of)[jobs["path_id"]]
    methods = {METHODS[m] for m in jobs["method"]}
    plan = replace(p.plan, jobs=jobs, n_paths=len(new_paths), n_layers=len(names),
                   method=methods.pop() if len(methods) == 1 else "mixed")
    plan.check([(k.n_inputs, k.n_outputs) for k in p.module.kernels])
    return replace(p, plan=plan, paths=new_paths, layer_names=names)


def _kernel_outputs(index: dict, path, settings: RenderSettings, n_stop: int, n_events: int,
                    jacobian: bool, cosines: tuple[int, ...]):
    """The outputs a path's kernels must have, with the rims their generation chose (read
    back from the kernel by the names the naming module gives each event's rim)."""
    first = index[kernel_name(path, None if settings.layout == "spectral" else 0)]
    present = set(first.outputs)
    rims = tuple(e for e in range(n_events) if OutputSpec(Role.RIM_R2, e).name in present)
    return render_outputs(n_stop, rims, jacobian, incidence=cosines), rims


def _jobs(lens: Lens, paths: list, wls: np.ndarray, settings: RenderSettings, module,
          layer_of: list[int], jacobian: bool,
          tables: ReflectanceTables | None) -> np.ndarray:
    """One job per path and wavelength: its kernel's output columns, Fresnel transmission
    (with ``tables``: of the refractions only, the reflections' rows and cosine columns),
    layer, and whether the pre-pass probes it (first, middle and last wavelength)."""
    probed = {0, len(wls) // 2, len(wls) - 1}
    jobs = empty_jobs(len(paths) * len(wls))
    index = {k.name: k for k in module.kernels} if module is not None else {}
    stop = lens.stop_index
    row = 0
    for path_id, path in enumerate(paths):
        events = path_events(lens, path)
        n_stop = sum(1 for ev in events if ev.surface == stop)
        cosines = () if tables is None else tables.events[path_id]
        if settings.exact:
            outputs, rim_events = exact_outputs(lens, path, incidence=tables is not None)
        else:
            outputs, rim_events = _kernel_outputs(index, path, settings, n_stop, len(events),
                                                  jacobian, cosines)
        transmission = np.atleast_1d(path_transmission(lens, path, wls) if tables is None
                                     else tables.transmission[path_id])
        for li, wl in enumerate(wls):
            b = jobs[row]
            if settings.exact:
                b["kernel"] = -1
            else:
                wl_index = None if settings.layout == "spectral" else li
                kernel = index[kernel_name(path, wl_index)]
                if tuple(kernel.outputs) != tuple(o.name for o in outputs):
                    raise OptionError(f"kernel {kernel.name!r} has outputs {kernel.outputs}; "
                                      "this render needs "
                                      f"{tuple(o.name for o in outputs)}")
                b["kernel"] = kernel.index
            b["n_inputs"] = 5 if settings.layout == "spectral" and not settings.exact else 4
            b["n_outputs"] = len(outputs)
            b["wavelength_nm"], b["lambda_index"] = float(wl), li
            b["transmission"] = float(transmission[li])
            b["path_id"], b["layer"], b["probe"] = path_id, layer_of[path_id], li in probed
            col = {(o.role.value, o.index): i for i, o in enumerate(outputs)}
            b["out_x"], b["out_y"] = col[("x", 0)], col[("y", 0)]
            b["out_dx"], b["out_dy"] = col[("dx", 0)], col[("dy", 0)]
            b["jac"] = col.get(("jacobian", 0), -1)
            b["n_stops"] = n_stop
            for k in range(n_stop):
                b["stop_cols"][2 * k] = col[("stop_x", k)]
                b["stop_cols"][2 * k + 1] = col[("stop_y", k)]
            b["n_rims"] = len(rim_events)
            for m, e in enumerate(rim_events):
                b["rim_cols"][m] = col[("rim_r2", e)]
                b["rim_r2"][m] = lens.surfaces[events[e].surface].semi_aperture ** 2
            b["n_reflect"] = len(cosines)
            for m, e in enumerate(cosines):
                b["cos_cols"][m] = col[("cos_i", e)]
                b["reflect_rows"][m] = tables.rows[path_id][li][m]
            row += 1
    return jobs


def _plate(source, settings: RenderSettings) -> tuple[object, str | None, tuple | None]:
    """An image source (a plate: an EXR path is read), its name and its (width, height) in
    pixels, which the sensor takes the aspect of (:func:`~flaregen.lens.adjust.with_aspect`);
    other sources as they are, without a size. An explicit ``width`` and ``height`` must have
    the plate's aspect."""
    name = None
    if isinstance(source, str | os.PathLike):
        from .images import read_exr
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


def _emitters(lens: Lens, source, settings: RenderSettings,
              name: str | None = None) -> tuple[Emitters, str]:
    if source is None:
        from .default_source import default_scene_source
        source = default_scene_source(lens)
    if isinstance(source, PointLight):
        source = [source]
    if isinstance(source, list | tuple) and all(isinstance(s, PointLight) for s in source):
        text = "; ".join(f"light {s.theta_x_deg:g},{s.theta_y_deg:g},{s.intensity:g}"
                         for s in source)
        return emitters_from_lights(lens, list(source)), text
    if isinstance(source, np.ndarray):
        return emitters_from_image(lens, source, settings.threshold,
                                   name or "source array"), name or "array"
    raise OptionError(f"source must be None, a PointLight (or list), an EXR path or an "
                      f"(H, W, 3) array; got {type(source).__name__}")


RASTER_EMITTERS = 256


def _methods(settings: RenderSettings, emitters: Emitters, paths: list) -> list[str]:
    """Each path's method. ``auto``: raster for point lights; for an image source, whose
    emitters have a footprint, splat for the primary image (its direction jitter integrates
    over each source pixel, so the light's image is the source resampled) and raster for the
    ghosts (per block of source pixels, :func:`.scene.clustered`: ghosts are far wider than
    the source pixels' footprints, and the raster is free of noise) while the source has at most
    :data:`RASTER_EMITTERS` emitting pixels; a larger source is splatted throughout, since
    the raster's cost grows with emitters times covered pixels."""
    if settings.method != "auto":
        return [settings.method] * len(paths)
    if not np.any(emitters.jitter):
        return ["raster"] * len(paths)
    ghosts = "raster" if emitters.count <= RASTER_EMITTERS else "splat"
    return ["splat" if p is None else ghosts for p in paths]


def _emitter_records(emitters: Emitters, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rec = np.zeros(emitters.count, dtype=EMITTER_DTYPE)
    rec["dx"], rec["dy"] = emitters.directions[:, 0], emitters.directions[:, 1]
    rec["jx"], rec["jy"] = emitters.jitter[:, 0], emitters.jitter[:, 1]
    rec["cos_in"], rec["group"], rec["samples"] = emitters.cos_in, emitters.group, counts
    probes = np.zeros(len(emitters.probes), dtype=PROBE_DTYPE)
    probes["dx"], probes["dy"] = emitters.probes[:, 0], emitters.probes[:, 1]
    probes["group"] = emitters.probes[:, 2].astype(np.int32)
    return rec, probes


def _stats(raw: dict, jobs: np.ndarray, paths: list, times: dict) -> dict:
    evaluated, landed = np.array(raw["evaluated"]), np.array(raw["landed"])
    prepass = np.array(raw["prepass"])
    ghost = np.array([paths[p] is not None for p in jobs["path_id"]], dtype=bool)
    ghost_evals = int(evaluated[ghost].sum() + prepass[ghost].sum())
    return {
        **times, "kernel_seconds": raw["kernel_seconds"],
        "raster_seconds": raw["raster_seconds"],
        "accumulate_seconds": raw["accumulate_seconds"], "threads": raw["threads"],
        "prepass_seconds": raw.get("prepass_seconds", 0.0),
        "tree_seconds": raw.get("tree_seconds", 0.0),
        "evaluated": int(evaluated.sum()), "prepass": int(prepass.sum()),
        "landed": int(landed.sum()), "outside": int(np.sum(raw["outside"])),
        "triangles": int(np.sum(raw["triangles"])), "splats": int(np.sum(raw["splats"])),
        "pixels": int(np.sum(raw["pixels"])),
        "ghost_evaluated": ghost_evals, "ghost_landed": int(landed[ghost].sum()),
        "ghost_landing_share": float(landed[ghost].sum() / ghost_evals) if ghost_evals else 0.0,
        "per_job": [{"path": paths[int(j["path_id"])], "wavelength_nm": float(j["wavelength_nm"]),
                     "evaluated": int(e), "landed": int(la), "prepass": int(p)}
                    for j, e, la, p in zip(jobs, evaluated, landed, prepass, strict=True)],
    }


STARBURST_SIZE = 511


def add_starbursts(image: np.ndarray, lens: Lens, emitters: Emitters, plan: RenderPlan,
                   settings: RenderSettings) -> None:
    """Add each point light's starburst (the iris's Fraunhofer pattern, a ``starburst``
    fraction of the light's power) at the light's primary image, found by the exact chief
    ray (from the centre of the entrance plane, at 550 nm). Image sources get none."""
    if not np.all(emitters.jitter == 0):
        return
    g = plan.grid
    wls = render_wavelengths(settings.wavelengths)
    for e in range(emitters.count):
        d = emitters.directions[e]
        chief = trace(lens, np.array([[0.0, 0.0, d[0], d[1]]]), 550.0, clip=False).rays[0]
        if not np.all(np.isfinite(chief[:2])):
            continue
        burst = _burst(lens, plan, settings, wls, plan.spectra[e] * emitters.cos_in[e])
        x, y = sensor_to_pixel(chief[0], chief[1], g.width, g.height, g.pixel_mm)
        place(image, burst.astype(np.float32), x, y)


def _burst(lens: Lens, plan: RenderPlan, settings: RenderSettings, wls: np.ndarray,
           spectrum: np.ndarray) -> np.ndarray:
    """One light's starburst: the pattern of its spectrum's shape (from the array cache:
    computed once per iris and colour), times its power (a pattern is linear in it)."""
    args = (STARBURST_SIZE, settings.blades, 2.0 * pupil_radius(lens), abs(lens.efl),
            plan.grid.pixel_mm, wls, plan.rgb)
    options = {"rotation_deg": settings.iris_rotation_deg, "texture": plan.texture}
    norm = float(np.abs(spectrum).sum())
    if not norm > 0.0:
        return starburst(*args, spectrum, settings.starburst, **options)
    shape = np.round(spectrum / norm, 12)
    inputs = (*args, shape, settings.starburst, settings.iris_rotation_deg, plan.texture)
    burst = cached_array("starburst", inputs,
                         lambda: starburst(*args, shape, settings.starburst, **options),
                         ("render/starburst.py",), np.float32)
    return burst * np.float32(norm)


def _settings(settings: RenderSettings | None, options: dict) -> RenderSettings:
    settings = settings or RenderSettings()
    if options:
        unknown = set(options) - set(RenderSettings.__dataclass_fields__)
        if unknown:
            raise OptionError(f"unknown render option(s) {sorted(unknown)}")
        settings = replace(settings, **options)
    return settings.validated()


def _plan(lens: Lens, settings: RenderSettings, emitters: Emitters, jobs: np.ndarray,
          wls: np.ndarray, n_paths: int, n_layers: int, method: str,
          full_aperture: float) -> RenderPlan:
    width = settings.width or lens.sensor.width_px
    height = settings.height or round(width * lens.sensor.height_px / lens.sensor.width_px)
    pixel_mm = lens.sensor.width_mm / width
    weights = channel_weights(wls)
    stop = lens.stop_index
    records, probes = _emitter_records(emitters, sample_counts(emitters, settings.samples))
    spectra = rgb_to_spectra(emitters.rgb, weights)
    if settings.method == "auto" and np.any(emitters.jitter) and method != "splat":
        # an image source whose ghosts are rasterised: its pixels are splatted (the primary
        # image), its ghosts rasterised per block of pixels
        blocks = clustered(emitters, settings.cluster_px)
        extra, _ = _emitter_records(blocks, np.zeros(blocks.count, dtype=np.int64))
        records["role"], extra["role"] = 1, 2
        records = np.concatenate([records, extra])
        spectra = np.vstack([spectra, rgb_to_spectra(blocks.rgb, weights)])
    return RenderPlan(
        grid=SensorGrid(width, height, pixel_mm),
        iris=IrisSpec(settings.blades, math.radians(settings.iris_rotation_deg),
                      lens.surfaces[stop].semi_aperture if stop is not None
                      else lens.entrance_radius, stop is not None),
        domain_radius=lens.domain_radius, aperture_area=math.pi * full_aperture**2,
        jobs=jobs, emitters=records, probes=probes,
        spectra=np.ascontiguousarray(spectra),
        rgb=np.ascontiguousarray(weights), n_paths=n_paths, method=method,
        prepass=PrepassSpec(coarse_margin_mm=0.5 * width * pixel_mm,
                            fine_margin_mm=4.0 * pixel_mm,
                            restrict_pupil=settings.restrict_pupil),
        raster=settings.raster, lambert=settings.lambert, seed=settings.seed,
        threads=settings.threads or os.cpu_count() or 1, packet=settings.packet,
        n_layers=n_layers)


@dataclass(frozen=True, eq=False)
class PreparedRender:
    """Everything a render computes before the native call: the lens (coated, stopped),
    the kernel module, the checked plan, the paths and layer names, the emitters."""

    lens: Lens
    settings: RenderSettings
    module: object
    plan: RenderPlan
    paths: list
    layer_names: list[str]
    emitters: Emitters
    source: object
    source_text: str


@dataclass(frozen=True, eq=False)
class RenderSetup:
    """The part of a render that its lights do not change (for point lights): the lens
    (coated, stopped), its kernel module, paths, layers, jobs (with their reflectance tables)
    and the iris texture. :func:`light_plan` adds the lights."""

    lens: Lens
    settings: RenderSettings
    module: object
    paths: list
    layer_names: list[str]
    jobs: np.ndarray
    method: str
    tables: ReflectanceTables | None
    texture: np.ndarray | None
    full_aperture: float


def scene_lenses(lens, settings: RenderSettings, lenient: bool = False,
                 plate_size: tuple | None = None) -> tuple[Lens, Lens, float]:
    """The lens as the render sees it (coated as ``settings.coating`` says, focused, stopped
    to ``settings.fstop``), the lens its kernels are built for (full aperture), and the
    entrance radius of the lens file's full aperture (a light's power enters that disc).
    ``plate_size``: an image source's (width, height), whose aspect the sensor takes."""
    lens = _with_coating(load_lens(lens, lenient=lenient), settings.coating)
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


def prepare_setup(lens: Lens, optics: Lens, full_aperture: float, paths: list,
                  settings: RenderSettings, emitters: Emitters, progress: bool = False,
                  module=None) -> RenderSetup:
    """The light-independent stages (kernel module, layers, reflectance tables, jobs) for
    ``emitters`` (their kind chooses the methods and, per-light, the kernels)."""
    methods = _methods(settings, emitters, paths)
    jacobian = "raster" in methods
    module = module if module is not None else _module(optics, settings, paths, jacobian,
                                                       progress, emitters)
    # layers are named from every path, so that the lights of a per-light render share them
    names, layer_of = _layer_names(paths, _fresnel_order(lens, paths), settings.layers)
    if fitted_route(settings, emitters):  # paths no ray of the fit lands on have no kernel
        have = {k.name for k in module.kernels}
        kept = [i for i, p in enumerate(paths) if kernel_name(p, 0) in have]
        paths, layer_of = [paths[i] for i in kept], [layer_of[i] for i in kept]
        methods = _methods(settings, emitters, paths)
    wls = render_wavelengths(settings.wavelengths)
    tables = reflectance_tables(lens, paths, wls) if settings.fresnel == "angle" else None
    jobs = _jobs(lens, paths, wls, settings, module, layer_of, jacobian, tables)
    jobs["method"] = [METHODS.index(methods[p]) for p in jobs["path_id"]]
    method = methods[0] if len(set(methods)) == 1 else "mixed"
    return RenderSetup(lens, settings, module, paths, names, jobs, method, tables,
                       iris_texture(settings.iris_texture, settings.dust, settings.seed),
                       full_aperture)


def light_plan(setup: RenderSetup, emitters: Emitters, check_jobs: bool = True) -> RenderPlan:
    """The checked plan of ``setup`` lit by ``emitters`` (``check_jobs=False``: the setup's
    jobs and tables are not checked again, as a session does after its first frame)."""
    s = setup
    wls = render_wavelengths(s.settings.wavelengths)
    plan = _plan(s.lens, s.settings, emitters, s.jobs, wls, len(s.paths), len(s.layer_names),
                 s.method, s.full_aperture)
    plan = replace(plan, reflectance=None if s.tables is None else s.tables.table,
                   texture=s.texture)
    plan.check([(k.n_inputs, k.n_outputs) for k in s.module.kernels], jobs=check_jobs)
    return plan


def prepare_render(lens, source=None, settings: RenderSettings | None = None,
                   progress: bool = False, lenient: bool = False, module=None,
                   **options) -> PreparedRender:
    """The stages up to the native call (see the module docstring); the plan is checked.
    ``module``: an already built kernel module of this lens and these settings (e.g. one
    shipped to a worker) instead of looking it up or building it."""
    settings = _settings(settings, options)
    source, source_name, plate_size = _plate(source, settings)
    lens, optics, full_aperture = scene_lenses(lens, settings, lenient, plate_size)
    paths = render_paths(lens, settings)
    emitters, source_text = _emitters(lens, source, settings, source_name)
    setup = prepare_setup(lens, optics, full_aperture, paths, settings, emitters, progress,
                          module)
    return PreparedRender(lens, settings, setup.module, light_plan(setup, emitters),
                          setup.paths, setup.layer_names, emitters, source, source_text)


def run_native(prepared: PreparedRender, plan: RenderPlan | None = None,
               progress: bool = False) -> tuple[list[np.ndarray], dict]:
    """The native render of ``plan`` (default: the prepared one): its layers and raw stats."""
    p = prepared
    plan = plan or p.plan
    exact = (exact_spec(p.lens, p.paths, plan.jobs, p.settings.fresnel == "angle")
             if p.settings.exact else None)
    with Progress(1, "render", enabled=progress) as bar:
        def report(done, total):
            bar.total = max(total, 1)
            bar.advance(done - bar.done)

        return p.module.native.render(plan.config(), plan.jobs, plan.emitters, plan.probes,
                                      plan.spectra, plan.rgb, exact,
                                      report if progress else None, plan.reflectance,
                                      plan.texture)


def render_scene(lens, source=None, settings: RenderSettings | None = None,
                 progress: bool = False, lenient: bool = False, module=None,
                 **options) -> RenderResult:
    """Render a flare; returns the image with its layers, metadata and statistics.

    Args:
        lens: a Lens or a lens name / path.
        source: None (the lens's default scene: the bundled spot for the seed's doublet, a
            point light otherwise), PointLight(s), an EXR path or an (H, W, 3) array.
        settings: a :class:`RenderSettings`; keyword ``options`` override its fields.
        progress: show progress on stderr.
        lenient: load a lens file leniently (see :func:`flaregen.load_lens`).
        module: the built kernel module to use (see :func:`prepare_render`).
    """
    t_start = time.perf_counter()
    settings = _settings(settings, options)
    sources = _one_by_one(source, settings, module)
    # one pass, or per-light kernels for each of several point lights
    prepared = [prepare_render(lens, one, settings, progress, lenient, module)
                for one in sources]
    prepared, t_rank = ranked_passes(prepared, settings, progress)
    passes, t_setup, t_native = [], time.perf_counter() - t_start, 0.0
    for p in prepared:
        t1 = time.perf_counter()
        layers, raw = run_native(p, progress=progress)
        t_native += time.perf_counter() - t1
        passes.append(finish_pass(p, layers, raw))
    times = {"setup_seconds": t_setup, "native_seconds": t_native,
             **({"ranking_seconds": t_rank} if t_rank is not None else {})}
    return assemble(passes, settings, times, t_start)


def ranked_passes(prepared: list[PreparedRender], settings: RenderSettings,
                  progress: bool = False) -> tuple[list[PreparedRender], float | None]:
    """``prepared`` with the ghosts a ``top:N`` / ``min:F`` selection keeps and the layers
    ``settings.layers`` names, both from the ranking render of these lights (the seconds it
    took; None when nothing is ranked)."""
    word, value = selection(settings.select)
    if not (settings.layers > 0 or word in ("top", "min")):
        return prepared, None
    from .ranking import rank_prepared

    ranking = rank_prepared(prepared, progress=progress)
    keep = ranking.chosen(word, value) if word in ("top", "min") else None
    return ([ranked_render(p, ranking.paths, keep, settings.layers) for p in prepared],
            ranking.seconds)


def finish_pass(p: PreparedRender, layers: list[np.ndarray], raw: dict) -> tuple:
    """One pass's layers with its starbursts added and its statistics: an item of
    :func:`assemble`'s ``passes``."""
    if p.settings.starburst > 0 and not p.settings.ghosts_only:
        add_starbursts(layers[0], p.lens, p.emitters, p.plan, p.settings)
    return p, layers, _stats(raw, p.plan.jobs, p.paths, {})


def assemble(passes: list[tuple], settings: RenderSettings, times: dict,
             t_start: float) -> RenderResult:
    """The result of a render's passes: their layers summed (and gamut-fixed), the image,
    statistics (with ``times`` and the wall time since ``t_start``) and metadata."""
    p = passes[0][0]
    layers = [sum(layer) for layer in zip(*(q[1] for q in passes), strict=True)]
    if settings.gamut_fix:
        for layer in layers:
            gamut_fix(layer, out=layer)
    image = layers[0].copy()
    for layer in layers[1:]:
        image += layer
    ghost_image = image - layers[0] if len(layers) > 1 else np.zeros_like(image)
    times = {"wall_seconds": time.perf_counter() - t_start, **times}
    stats = {**_merged_stats([q[2] for q in passes]), **times}
    wls = render_wavelengths(settings.wavelengths)
    paths = list(dict.fromkeys(path for q in passes for path in q[0].paths))
    methods = {q[0].plan.method for q in passes}
    metadata = {
        "lens": p.lens.name, "source": "; ".join(q[0].source_text for q in passes),
        "mode": "exact" if settings.exact else "poly",
        "method": methods.pop() if len(methods) == 1 else "mixed",
        "paths": ";".join("primary" if q is None else ",".join(map(str, q)) for q in paths),
        "wavelengths_nm": ",".join(f"{w:g}" for w in wls), "samples": settings.samples,
        "form": settings.form, "kernel_forms": _kernel_forms([q[0].module for q in passes]),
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


def _kernel_forms(modules) -> str:
    """The forms the kernels of a render ran in, as ``form:count`` (``auto`` picks per
    kernel); ``none`` without kernels."""
    tally: dict[str, int] = {}
    for module in modules:
        for kernel in getattr(module, "kernels", ()):
            tally[kernel.form] = tally.get(kernel.form, 0) + 1
    return ",".join(f"{form}:{n}" for form, n in sorted(tally.items())) or "none"


def _one_by_one(source, settings: RenderSettings, module) -> list:
    """The sources of a render's passes: per-light kernels serve one point light, so several
    point lights render one by one (their layers add up); anything else is one pass."""
    several = (isinstance(source, (list, tuple)) and len(source) > 1
               and all(isinstance(s, PointLight) for s in source))
    if not ((settings.per_light or settings.piecewise) and not settings.exact and several):
        return [source]
    if module is not None:
        raise OptionError("a per-light render of several lights builds one kernel module per "
                          "light; it cannot take a prebuilt module")
    return [[light] for light in source]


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


def render_image(lens, source=None, **options) -> np.ndarray:
    """Render a flare and return the (H, W, 3) float32 linear-sRGB image.

    ``options`` are :class:`RenderSettings` fields (width, height, wavelengths, bounces,
    degree, form, samples, blades, ghosts_only, exact, method, prune, seed, ...).
    """
    return render_scene(lens, source, **options).image
