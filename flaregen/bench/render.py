"""Render benchmark: the raster method against the splat method at equal noise, and the
kernels against the native exact tracer (``--exact``), in one run.

Takes a scene (lens, light and render options; default: the default scene at a given size);
renders it with the raster method (median of ``repeats`` runs, warm kernels) and with the
splat method at ``samples`` per path and wavelength, and measures the splat image's Monte
Carlo noise in the ghosts' bright interiors as the noise of its difference from the raster
image (:func:`block_noise`: the median over 16x16 blocks of the residual std after removing
a plane, over the raster image's mean there; the ghosts' own edges and gradients cancel in
the difference). The raster image's own noise is bounded by ``target_noise`` (0.005, the
bound the tests check on single ghosts); the bench extrapolates the splat samples (noise ~
1 / sqrt(N)) and time (linear in N above its fixed cost) needed to reach it. Reports the native time
split (grid evaluation in the kernels, rasterisation, accumulation) and ns per covered pixel,
and the exact render of the same scene: its time over the raster render's (median of
``repeats`` each) and the two images' cosine and energy ratio.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["RenderBench", "block_noise", "flat_interior", "run_render_bench"]


def flat_interior(image: np.ndarray, level: float = 0.3, margin: int = 6) -> np.ndarray:
    """Pixels brighter than ``level`` x the maximum and ``margin`` pixels from any darker
    pixel: the interiors of the brightest ghosts."""
    lum = image.mean(axis=-1)
    inner = lum > level * lum.max()
    for _ in range(margin):
        inner &= np.roll(inner, 1, 0) & np.roll(inner, -1, 0) & np.roll(inner, 1, 1) & \
            np.roll(inner, -1, 1)
    return inner


def block_noise(image: np.ndarray, mask: np.ndarray, block: int = 16,
                reference: np.ndarray | None = None) -> float:
    """Median over ``block``-square blocks inside ``mask`` of the residual std after a
    least-squares plane, over the block's mean; with ``reference``, of ``image - reference``
    over the reference's mean (NaN when no block lies inside)."""
    lum = image.mean(axis=-1)
    ref = lum if reference is None else reference.mean(axis=-1)
    if reference is not None:
        lum = lum - ref
    yy, xx = np.mgrid[0:block, 0:block]
    design = np.column_stack([np.ones(block * block), xx.ravel(), yy.ravel()])
    values = []
    for y in range(0, lum.shape[0] - block, block):
        for x in range(0, lum.shape[1] - block, block):
            if mask[y:y + block, x:x + block].all():
                v = lum[y:y + block, x:x + block].ravel().astype(np.float64)
                resid = v - design @ np.linalg.lstsq(design, v, rcond=None)[0]
                values.append(resid.std() / ref[y:y + block, x:x + block].mean())
    return float(np.median(values)) if values else float("nan")


@dataclass(frozen=True)
class RenderBench:
    width: int
    height: int
    paths: int
    wavelengths: int
    raster_seconds: float
    raster_native_seconds: float
    raster_kernel_seconds: float
    raster_raster_seconds: float
    raster_accumulate_seconds: float
    raster_pixels: int
    raster_ns_per_pixel: float
    raster_noise: float  # the bound the tests check
    splat_samples: int
    splat_seconds: float
    splat_noise: float
    target_noise: float
    splat_samples_at_target: float
    splat_seconds_at_target: float
    speedup_at_equal_noise: float
    exact_seconds: float
    exact_native_seconds: float
    exact_over_poly: float      # exact render time / raster render time (wall, medians)
    exact_cosine: float         # image cosine, kernels against the exact tracer
    exact_energy_ratio: float   # image energy, kernels over the exact tracer

    def as_dict(self) -> dict:
        return asdict(self)


def run_render_bench(lens, light, options: dict, samples: int = 400_000, repeats: int = 3,
                     target_noise: float = 0.005, progress=None) -> RenderBench:
    """Raster and splat on one scene, timed in this run (see the module docstring)."""
    from ..render import compare_images, render_scene

    say = progress or (lambda text: None)
    render_scene(lens, light, method="raster", **options)  # warm: kernels built
    say("raster")
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        result = render_scene(lens, light, method="raster", **options)
        runs.append((time.perf_counter() - t, result))
    wall = statistics.median(r[0] for r in runs)
    raster = runs[-1][1]
    mask = flat_interior(raster.ghost_image)
    say("splat")
    render_scene(lens, light, method="splat", samples=1000, **options)  # warm
    t0 = time.perf_counter()
    small = render_scene(lens, light, method="splat", samples=1000, **options)
    fixed = time.perf_counter() - t0
    t0 = time.perf_counter()
    splat = render_scene(lens, light, method="splat", samples=samples, **options)
    splat_seconds = time.perf_counter() - t0
    del small
    splat_noise = block_noise(splat.ghost_image, mask, reference=raster.ghost_image)
    target = target_noise
    needed = samples * (splat_noise / target) ** 2
    at_target = fixed + (splat_seconds - fixed) * needed / samples
    say("exact")
    exact_runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        exact = render_scene(lens, light, method="raster", exact=True, **options)
        exact_runs.append((time.perf_counter() - t, exact))
    exact_wall = statistics.median(r[0] for r in exact_runs)
    exact = exact_runs[-1][1]
    metrics = compare_images(raster.image, exact.image)
    s = raster.stats
    return RenderBench(
        width=raster.image.shape[1], height=raster.image.shape[0],
        paths=len(raster.metadata["paths"].split(";")),
        wavelengths=len(raster.metadata["wavelengths_nm"].split(",")), raster_seconds=wall,
        raster_native_seconds=s["native_seconds"], raster_kernel_seconds=s["kernel_seconds"],
        raster_raster_seconds=s["raster_seconds"],
        raster_accumulate_seconds=s["accumulate_seconds"], raster_pixels=s["pixels"],
        raster_ns_per_pixel=1e9 * s["raster_seconds"] / max(s["pixels"], 1),
        raster_noise=target_noise, splat_samples=samples, splat_seconds=splat_seconds,
        splat_noise=splat_noise, target_noise=target, splat_samples_at_target=needed,
        splat_seconds_at_target=at_target, speedup_at_equal_noise=at_target / wall,
        exact_seconds=exact_wall, exact_native_seconds=exact.stats["native_seconds"],
        exact_over_poly=exact_wall / wall, exact_cosine=metrics.cosine,
        exact_energy_ratio=float(raster.image.sum() / exact.image.sum()))
