"""The pruning sweep (the seed thesis's figure 14): kernel time against image error.

Takes a lens, a ghost, a degree and pruning levels of ``bound`` and ``budget``; for each
level it times the very Horner kernel a one-wavelength ghost render uses (rim outputs
included, compiled once per level) and renders a small ghost-only image with it (same seed
and samples for every level), and returns per level the terms, ns per ray, the speed-up over
the unpruned kernel, the max sensor error against the exact tracer and the image
L-infinity difference to the unpruned render.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..accuracy import ACCURACY_SEED, sensor_error
from ..build import build
from ..codegen import generate
from ..domain import landing_samples
from ..kernels import lens_kernels
from ..lens.model import Lens
from ..poly.system import PolySystem
from .timing import bench_inputs, median

__all__ = ["SWEEP_LEVELS", "SweepRow", "run_sweep"]

SWEEP_LEVELS = (("bound", "1e-4"), ("bound", "1e-3"), ("bound", "1e-2"), ("bound", "1e-1"),
                ("bound", "1"), ("budget", "0.25px"), ("budget", "1px"), ("budget", "4px"),
                ("budget", "16px"), ("budget", "64px"), ("budget", "256px"))


@dataclass(frozen=True)
class SweepRow:
    method: str
    level: str
    terms: int
    ns_per_ray: float
    speedup: float
    max_error_px: float
    image_linf: float
    image_linf_relative: float


def _max_error_px(system: PolySystem, lens: Lens, ghost) -> float:
    data = landing_samples(lens, ghost, 550.0, 5000, ACCURACY_SEED)
    return float(sensor_error(system, data.inputs, data.exact).max() / lens.sensor.pixel_mm)


def _render_kernel(lens: Lens, ghost, degree: int, dtype: str, passes: tuple[str, ...]):
    """The module, kernel name and system that a one-wavelength, ghost-only render with
    ``passes`` uses (same systems, rim outputs included, same sources: one compile)."""
    systems = lens_kernels(lens, degree=degree, wavelengths=1, prune=list(passes),
                           layout="baked", primary=False, ghosts=[ghost])
    (name, system), = systems.items()
    return build(generate(systems, form="horner", dtype=dtype)), name, system


def run_sweep(lens: Lens, ghost, degree: int, dtype: str = "float32", rays: int = 1 << 16,
              repeats: int = 7, levels=SWEEP_LEVELS, samples: int = 400_000,
              progress: Callable[[str], None] | None = None) -> tuple[SweepRow, ...]:
    """Horner kernel time against the image L-infinity difference to the all-terms render,
    for pruning levels of ``bound`` and ``budget`` (see the module docstring)."""
    from ..render import PointLight, render_scene

    say = progress or (lambda text: None)
    theta = 0.4 * lens.field_angle_deg / math.sqrt(2.0)
    light = PointLight(theta, theta)
    # the whole pupil is sampled so that every level draws the same rays (the pre-pass would
    # keep slightly different cells for each kernel): the difference is the polynomials' alone;
    # normal-incidence coatings, so that the render uses exactly the timed kernel
    options = {"fresnel": "normal", "width": 192, "height": 108, "wavelengths": 1,
               "samples": samples, "ghosts_only": True, "ghosts": (tuple(ghost),), "degree": degree,
               "dtype": dtype, "form": "horner", "layout": "baked", "restrict_pupil": False,
               "method": "splat"}
    x = None
    results = []
    for method, level in (("none", "-"), *levels):
        passes = () if method == "none" else (f"{method}:{level}",)
        say(f"sweep: {method}:{level}")
        module, name, system = _render_kernel(lens, ghost, degree, dtype, passes)
        if x is None:
            x = bench_inputs(system, lens, rays)
        soa = np.ascontiguousarray(x.T, dtype=dtype)
        out = np.empty((system.n_outputs, rays), dtype=dtype)
        ns = median(module.native.time_batch(module.kernel(name).index, soa, out, repeats, 1))
        image = render_scene(lens, light, prune=passes, **options).image
        results.append((method, level, system, ns, image))
    return _sweep_rows(results, lens, ghost)


def _sweep_rows(results: list, lens: Lens, ghost) -> tuple[SweepRow, ...]:
    from ..render import compare_images

    _, _, _, base_ns, reference = results[0]
    rows = []
    for method, level, system, ns, image in results:
        metrics = compare_images(image, reference)
        rows.append(SweepRow(method=method, level=level, terms=system.terms, ns_per_ray=ns,
                             speedup=base_ns / ns,
                             max_error_px=_max_error_px(system, lens, ghost),
                             image_linf=metrics.linf,
                             image_linf_relative=metrics.linf / max(metrics.reference_max,
                                                                    1e-300)))
    return tuple(rows)
