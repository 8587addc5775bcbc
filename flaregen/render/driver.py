"""The render driver: lens + light sources + settings in, an HDR flare image out.

Stages (each a call): kernels (:func:`flaregen.lens_kernels`, compiled and cached), emitters
(:mod:`.scene`), jobs (one per path and wavelength: kernel, Fresnel transmission, output
columns), the native renderer (``cpp_runtime/render.hpp``: pupil pre-pass, packets, iris,
splatting, both cores), then the seed's gamut fix. With ``exact=True`` the same renderer calls
the exact tracer instead of the kernels (slow; for validation).

Image frame: columns along sensor +x, rows downwards along sensor -y; the image spans the
sensor's width (``width`` pixels) and ``height`` pixels of the same pitch. Pixel values are
the light's power deposited per pixel (times the Lambert cosine of the arriving ray, the
seed's term, unless ``lambert=False``), with a light's power entering the entrance disc equal
to its intensity (RGB) times cos(theta_in).
"""

from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import OptionError
from ..ghosts import enumerate_ghosts, path_transmission
from ..kernels import LAYOUTS, lens_kernels, render_wavelengths
from ..lens import load_lens
from ..lens.model import Lens
from ..path import path_events, path_name, validate_reflections
from ..progress import Progress
from ..settings import DTYPE_CHOICES, FORM_CHOICES, OPTIONS, kernel_passes
from ..trace import trace
from .scene import Emitters, PointLight, emitters_from_image, emitters_from_lights, sample_counts
from .spectrum import channel_weights, gamut_fix, rgb_to_spectra

__all__ = ["RenderResult", "RenderSettings", "render", "render_scene"]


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
    ghosts: tuple[tuple[int, ...], ...] | None = None  # explicit paths instead of bounces
    lambert: bool = True
    restrict_pupil: bool = True
    gamut_fix: bool = True
    packet: int = 256

    def validated(self) -> RenderSettings:
        for name in ("wavelengths", "degree", "samples", "packet"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise OptionError(f"{name} must be a positive integer, got {value!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or not 1 <= value <= 16384):
                raise OptionError(f"{name} must be an integer in 1..16384, got {value!r}")
        if self.blades != 0 and not 3 <= self.blades <= 64:
            raise OptionError(f"blades must be 0 (round) or 3..64, got {self.blades}")
        if not isinstance(self.seed, int) or not 0 <= self.seed < 2**63:
            raise OptionError(f"seed must be an integer in 0..2^63-1, got {self.seed!r}")
        if not math.isfinite(self.iris_rotation_deg):
            raise OptionError(f"iris rotation must be finite, got {self.iris_rotation_deg!r}")
        cores = os.cpu_count() or 1
        if self.threads is not None and not 1 <= self.threads <= 4 * cores:
            raise OptionError(f"threads must lie in 1..{4 * cores}, got {self.threads}")
        if any(p.strip().lower().startswith("bake") for p in self.prune):
            raise OptionError("bake is not a render pass: it removes a kernel input the "
                              "renderer drives (use --wavelengths or --layout instead)")
        if not self.bounces or not set(self.bounces) <= {2, 4}:
            raise OptionError(f"bounces must be 2 and/or 4, got {self.bounces}")
        for name, choices in (("form", FORM_CHOICES), ("dtype", DTYPE_CHOICES),
                              ("layout", LAYOUTS)):
            if getattr(self, name) not in choices:
                raise OptionError(f"{name} must be one of {', '.join(choices)}, got "
                                  f"{getattr(self, name)!r}")
        return self

    @property
    def passes(self) -> list[str]:
        return kernel_passes(self.prune, self.refit)


@dataclass(frozen=True)
class RenderResult:
    """The image and what it took to make it."""

    image: np.ndarray
    metadata: dict[str, str]
    stats: dict = field(default_factory=dict)


def _paths(lens: Lens, settings: RenderSettings) -> list:
    paths: list = [] if settings.ghosts_only else [None]
    if settings.ghosts is not None:
        paths.extend(validate_reflections(lens, g) for g in settings.ghosts)
        return paths
    for b in settings.bounces:
        paths.extend(g.reflections for g in enumerate_ghosts(lens, b))
    return paths


def _module(lens: Lens, settings: RenderSettings, paths: list, progress: bool):
    """The kernel module of this render (from the cache's recipe index when warm)."""
    from ..build import build_recipe
    from ..codegen import generate

    ghosts = [p for p in paths if p is not None]
    recipe = {"lens": repr(lens), "degree": settings.degree, "wavelengths": settings.wavelengths,
              "passes": settings.passes, "layout": settings.layout, "paths": repr(paths),
              "form": settings.form, "dtype": settings.dtype}

    def sources():
        systems = lens_kernels(lens, degree=settings.degree, wavelengths=settings.wavelengths,
                               prune=settings.passes, layout=settings.layout,
                               primary=None in paths, ghosts=ghosts)
        return generate(systems, form=settings.form, dtype=settings.dtype)

    with Progress(len(paths) * settings.wavelengths + 2, "build", enabled=progress) as bar:
        def report(done, total, label):
            bar.total = max(total, 1)
            bar.advance(done - bar.done, label)
        return build_recipe(recipe, sources, progress=report)


_RIM = re.compile(r"^rim(\d+)_r2$")


def _check_kernel(kernel, n_stop: int) -> None:
    """The renderer drives inputs x, y, dx, dy (and lambda) and reads x, y, dx, dy and the
    stop crossings: refuse kernels that do not have them."""
    inputs = tuple(kernel.inputs)
    if inputs[:4] != ("x", "y", "dx", "dy") or inputs[4:] not in ((), ("lambda",)):
        raise OptionError(f"kernel {kernel.name!r} has inputs {inputs}; a render needs "
                          "x, y, dx, dy (and lambda)")
    needed = {"x", "y", "dx", "dy"} | {f"stop{k}_{a}" for k in range(n_stop) for a in "xy"}
    if not needed <= set(kernel.outputs):
        raise OptionError(f"kernel {kernel.name!r} lacks outputs "
                          f"{sorted(needed - set(kernel.outputs))} a render needs")


def _kernel_columns(lens: Lens, events, kernel, n_stop: int) -> dict:
    """Where a job finds its inputs and outputs in the kernel's rows."""
    _check_kernel(kernel, n_stop)
    outputs = list(kernel.outputs)
    stop_cols = [outputs.index(f"stop{k}_{axis}") for k in range(n_stop) for axis in "xy"]
    rims = [(i, int(m.group(1))) for i, o in enumerate(outputs) if (m := _RIM.match(o))]
    return {"kernel": kernel.index, "n_inputs": len(kernel.inputs), "n_outputs": len(outputs),
            "out_x": outputs.index("x"), "out_y": outputs.index("y"),
            "out_dx": outputs.index("dx"), "out_dy": outputs.index("dy"),
            "stop_cols": stop_cols, "rim_cols": [i for i, _ in rims],
            "rim_r2": [lens.surfaces[events[e].surface].semi_aperture ** 2 for _, e in rims]}


def _exact_columns(n_stop: int) -> dict:
    """The exact evaluator's rows: x, y, dx, dy, then the stop crossings; it clips at every
    rim itself."""
    return {"kernel": -1, "n_inputs": 4, "n_outputs": 4 + 2 * n_stop, "out_x": 0, "out_y": 1,
            "out_dx": 2, "out_dy": 3, "stop_cols": list(range(4, 4 + 2 * n_stop)),
            "rim_cols": [], "rim_r2": []}


def _jobs(lens: Lens, paths: list, wls: np.ndarray, settings: RenderSettings, module) -> list:
    """One job per path and wavelength: its kernel's columns, Fresnel transmission, indices."""
    jobs = []
    index = {k.name: k for k in module.kernels}
    for path_id, path in enumerate(paths):
        events = path_events(lens, path)
        n_stop = sum(1 for ev in events if ev.surface == lens.stop_index)
        transmission = np.atleast_1d(path_transmission(lens, path, wls))
        for li, wl in enumerate(wls):
            name = path_name(path) if settings.layout == "spectral" else \
                f"{path_name(path)}_w{li:02d}"
            columns = _exact_columns(n_stop) if settings.exact else \
                _kernel_columns(lens, events, index[name], n_stop)
            jobs.append({**columns, "wavelength_nm": float(wl), "lambda_index": li,
                         "transmission": float(transmission[li]), "path_id": path_id})
    return jobs


def _probe_jobs(jobs: list, n_paths: int, n_wavelengths: int) -> list[list[int]]:
    """Per path, the jobs whose kernels the pupil pre-pass probes: the first, middle and last
    wavelength (the kept region is their union, so lateral colour is covered)."""
    wanted = sorted({0, n_wavelengths // 2, n_wavelengths - 1})
    out: list[list[int]] = [[] for _ in range(n_paths)]
    for index, job in enumerate(jobs):
        if job["lambda_index"] in wanted:
            out[job["path_id"]].append(index)
    return out


def _exact_evaluator(lens: Lens, paths: list):
    def evaluate(inputs: np.ndarray, path_id: int, wavelength_nm: float) -> np.ndarray:
        result = trace(lens, inputs[:4].T, wavelength_nm, ghost=paths[path_id])
        stops = result.stop_points.reshape(len(result.rays), -1)
        out = np.hstack([result.rays, stops])
        out[~result.valid] = np.nan
        return np.ascontiguousarray(out.T)
    return evaluate


def _emitters(lens: Lens, source, settings: RenderSettings) -> tuple[Emitters, str]:
    from .images import read_exr

    if source is None:
        from .default_source import default_source
        return emitters_from_image(lens, default_source(lens), settings.threshold,
                                   "default source"), "default source"
    if isinstance(source, PointLight):
        source = [source]
    if isinstance(source, list | tuple) and all(isinstance(s, PointLight) for s in source):
        text = "; ".join(f"light {s.theta_x_deg:g},{s.theta_y_deg:g},{s.intensity:g}"
                         for s in source)
        return emitters_from_lights(lens, list(source)), text
    if isinstance(source, str | Path):
        return emitters_from_image(lens, read_exr(source), settings.threshold,
                                   str(source)), str(source)
    if isinstance(source, np.ndarray):
        return emitters_from_image(lens, source, settings.threshold, "source array"), "array"
    raise OptionError(f"source must be None, a PointLight (or list), an EXR path or an "
                      f"(H, W, 3) array; got {type(source).__name__}")


def render_scene(lens, source=None, settings: RenderSettings | None = None,
                 progress: bool = False, **options) -> RenderResult:
    """Render a flare; returns the image with its metadata and statistics.

    Args:
        lens: a Lens or a lens name / path.
        source: None (the bundled source), PointLight(s), an EXR path or an (H, W, 3) array.
        settings: a :class:`RenderSettings`; keyword ``options`` override its fields.
        progress: show progress on stderr.
    """
    t_start = time.perf_counter()
    lens = load_lens(lens)
    settings = (settings or RenderSettings())
    if options:
        unknown = set(options) - set(RenderSettings.__dataclass_fields__)
        if unknown:
            raise OptionError(f"unknown render option(s) {sorted(unknown)}")
        from dataclasses import replace
        settings = replace(settings, **options)
    settings = settings.validated()
    width = settings.width or lens.sensor.width_px
    height = settings.height or round(width * lens.sensor.height_px / lens.sensor.width_px)
    pixel_mm = lens.sensor.width_mm / width
    wls = render_wavelengths(settings.wavelengths)
    paths = _paths(lens, settings)
    if not paths:
        raise OptionError("nothing to render: no ghost paths and --ghosts-only")
    emitters, source_text = _emitters(lens, source, settings)
    module = _module(lens, settings, paths, progress)
    t_setup = time.perf_counter()
    weights = channel_weights(wls)
    spectra = rgb_to_spectra(emitters.rgb, weights)
    counts = sample_counts(emitters, settings.samples)
    stop = lens.stop_index
    config = {
        "width": width, "height": height, "pixel_mm": pixel_mm,
        "half_w": 0.5 * width * pixel_mm, "half_h": 0.5 * height * pixel_mm,
        "blades": settings.blades, "iris_rotation": math.radians(settings.iris_rotation_deg),
        "stop_radius": lens.surfaces[stop].semi_aperture if stop is not None
        else lens.entrance_radius, "has_stop": stop is not None,
        "entrance_radius": lens.entrance_radius, "coarse": 32, "fine": 8,
        "coarse_margin_mm": 0.5 * width * pixel_mm, "fine_margin_mm": 4.0 * pixel_mm,
        "restrict_pupil": settings.restrict_pupil, "lambert": settings.lambert,
        "seed": settings.seed, "threads": settings.threads or os.cpu_count() or 1,
        "packet": settings.packet, "cells_per_unit": 256,
    }
    if settings.exact:  # the tracer runs in Python: one thread, large packets
        config["threads"] = 1
        config["packet"] = max(settings.packet, 8192)
    jobs = _jobs(lens, paths, wls, settings, module)
    with Progress(1, "render", enabled=progress) as bar:
        def report(done, total):
            bar.total = max(total, 1)
            bar.advance(done - bar.done)

        t_native = time.perf_counter()
        image, raw = module.native.render(
            config, jobs, _probe_jobs(jobs, len(paths), len(wls)), emitters.packed(), counts,
            np.ascontiguousarray(emitters.probes, dtype=np.float64),
            np.ascontiguousarray(spectra, dtype=np.float64),
            np.ascontiguousarray(weights, dtype=np.float64),
            _exact_evaluator(lens, paths) if settings.exact else None,
            report if progress else None)
        raw["native_seconds"] = time.perf_counter() - t_native
    if settings.gamut_fix:
        image = gamut_fix(image)
    t_end = time.perf_counter()
    stats = _stats(raw, jobs, paths, t_start, t_setup, t_end)
    metadata = {
        "lens": lens.name, "source": source_text, "mode": "exact" if settings.exact else "poly",
        "paths": ";".join("primary" if p is None else ",".join(map(str, p)) for p in paths),
        "wavelengths_nm": ",".join(f"{w:g}" for w in wls), "samples": str(settings.samples),
        "form": settings.form, "dtype": settings.dtype, "degree": str(settings.degree),
        "layout": settings.layout, "blades": str(settings.blades), "seed": str(settings.seed),
        "passes": "+".join(settings.passes) or "none", "flaregen_version": __version__,
    }
    return RenderResult(image=np.ascontiguousarray(image, dtype=np.float32), metadata=metadata,
                        stats=stats)


def _stats(raw: dict, jobs: list, paths: list, t0: float, t_setup: float, t_end: float) -> dict:
    evaluated = np.array(raw["evaluated"])
    landed = np.array(raw["landed"])
    prepass = np.array(raw["prepass"])
    ghost = np.array([paths[j["path_id"]] is not None for j in jobs])
    ghost_evals = int(evaluated[ghost].sum() + prepass[ghost].sum())
    return {
        "wall_seconds": t_end - t0, "setup_seconds": t_setup - t0,
        "render_seconds": t_end - t_setup, "native_seconds": raw["native_seconds"],
        "kernel_seconds": raw["kernel_seconds"],
        "threads": raw["threads"], "evaluated": int(evaluated.sum()),
        "prepass": int(prepass.sum()), "landed": int(landed.sum()),
        "ghost_evaluated": ghost_evals, "ghost_landed": int(landed[ghost].sum()),
        "ghost_landing_share": float(landed[ghost].sum() / ghost_evals) if ghost_evals else 0.0,
        "per_job": [{"path": paths[j["path_id"]], "wavelength_nm": j["wavelength_nm"],
                     "evaluated": int(e), "landed": int(la), "prepass": int(p)}
                    for j, e, la, p in zip(jobs, evaluated, landed, prepass, strict=True)],
    }


def render(lens, source=None, **options) -> np.ndarray:
    """Render a flare and return the (H, W, 3) float32 linear-sRGB image.

    ``options`` are :class:`RenderSettings` fields (width, height, wavelengths, bounces,
    degree, form, samples, blades, ghosts_only, exact, prune, seed, ...).
    """
    return render_scene(lens, source, **options).image
