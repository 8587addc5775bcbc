"""The render plan: what Python hands the native renderer, typed and checked once.

:class:`RenderPlan` is frozen. Its scalar configuration is a few small frozen dataclasses;
its jobs, emitters and probes are numpy structured arrays whose dtypes
(:data:`JOB_DTYPE`, :data:`EMITTER_DTYPE`, :data:`PROBE_DTYPE`) are the one definition of
those fields (``cpp_runtime/render.hpp`` reads them by these names, and
``cpp_runtime/fg_plan.hpp:check_plan`` checks them again). :meth:`RenderPlan.check`
refuses every bad value with an :class:`~flaregen.errors.OptionError` naming the field,
before any native call; derived values (half extents) are computed, never passed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import OptionError

__all__ = ["EMITTER_DTYPE", "JOB_DTYPE", "MAX_REFLECTIONS", "MAX_RIMS", "MAX_STOPS", "METHODS",
           "PROBE_DTYPE",
           "IrisSpec", "PrepassSpec", "RasterSpec", "RenderPlan", "SensorGrid", "empty_jobs"]

MAX_STOPS = 8
MAX_RIMS = 32
MAX_REFLECTIONS = 6
METHODS = ("splat", "raster")

JOB_DTYPE = np.dtype([
    ("kernel", np.int32), ("n_inputs", np.int32), ("n_outputs", np.int32),
    ("wavelength_nm", np.float64), ("lambda_index", np.int32), ("transmission", np.float64),
    ("path_id", np.int32), ("layer", np.int32), ("method", np.int32), ("probe", np.int32),
    ("out_x", np.int32), ("out_y", np.int32), ("out_dx", np.int32), ("out_dy", np.int32),
    ("jac", np.int32), ("n_stops", np.int32), ("stop_cols", np.int32, (2 * MAX_STOPS,)),
    ("n_rims", np.int32), ("rim_cols", np.int32, (MAX_RIMS,)),
    ("rim_r2", np.float64, (MAX_RIMS,)), ("n_reflect", np.int32),
    ("cos_cols", np.int32, (MAX_REFLECTIONS,)), ("reflect_rows", np.int32, (MAX_REFLECTIONS,)),
])
# role: 0 every job uses the emitter; 1 splat jobs only; 2 raster jobs only (a cluster)
EMITTER_DTYPE = np.dtype([("dx", np.float64), ("dy", np.float64), ("jx", np.float64),
                          ("jy", np.float64), ("cos_in", np.float64), ("group", np.int32),
                          ("samples", np.int64), ("role", np.int32)])
PROBE_DTYPE = np.dtype([("dx", np.float64), ("dy", np.float64), ("group", np.int32)])


def empty_jobs(n: int) -> np.ndarray:
    """``n`` zeroed jobs (fill the fields, then :meth:`RenderPlan.check`)."""
    jobs = np.zeros(n, dtype=JOB_DTYPE)
    jobs["jac"] = -1
    jobs["method"] = METHODS.index("raster")
    return jobs


@dataclass(frozen=True)
class SensorGrid:
    """The image: ``width`` x ``height`` pixels of ``pixel_mm``, centred on the axis."""

    width: int
    height: int
    pixel_mm: float

    @property
    def half_w(self) -> float:
        return 0.5 * self.width * self.pixel_mm

    @property
    def half_h(self) -> float:
        return 0.5 * self.height * self.pixel_mm


@dataclass(frozen=True)
class IrisSpec:
    """A polygonal iris of ``blades`` (0: round) at the stop, or at the entrance disc when the
    lens has no stop; ``stop_radius`` is the stop's semi-aperture (or that disc's radius)."""

    blades: int = 0
    rotation_rad: float = 0.0
    stop_radius: float = 0.0
    has_stop: bool = False


@dataclass(frozen=True)
class PrepassSpec:
    """The pupil pre-pass (``cpp_runtime/fg_prepass.hpp``): a ``scan`` grid over the domain
    finds the square where rays can pass, a ``coarse`` x ``fine`` grid over it the cells."""

    coarse: int = 32
    fine: int = 8
    coarse_margin_mm: float = 0.0
    fine_margin_mm: float = 0.0
    restrict_pupil: bool = True
    scan: int = 128


@dataclass(frozen=True)
class RasterSpec:
    """Quadtree refinement limits of the raster method (see ``cpp_runtime/fg_raster.hpp``).

    A cell crossed by an edge is refined while the edge bends by more than ``max_bend_px``
    across it and down to ``edge_cell_px``; the bend bounds the edge's error, so 6 px cells
    (and 64 px cells where nothing bends) draw the default scene as 3 px (32 px) cells did
    (ghosts: cosine 0.999996, energy +2e-5 at 960 px; both equally close to a render with
    1 px edge cells) with 0.40 of the triangles."""

    max_depth: int = 6
    max_cell_px: float = 64.0
    max_bend_px: float = 0.25
    max_density: float = 0.004
    edge_cell_px: float = 6.0
    splat_area_px: float = 1.0
    splat_cell_px: float = 0.75


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise OptionError(f"render plan: {what}")


def _is_int(v) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


@dataclass(frozen=True, eq=False)
class RenderPlan:
    """Everything one native render takes (see the module docstring)."""

    grid: SensorGrid
    iris: IrisSpec
    domain_radius: float    # mm: rays enter from the disc of this radius on z = 0
    aperture_area: float    # mm^2: a light's power (intensity x cos theta) enters this area
    jobs: np.ndarray
    emitters: np.ndarray
    probes: np.ndarray
    spectra: np.ndarray  # (emitters, wavelengths)
    rgb: np.ndarray      # (wavelengths, 3)
    n_paths: int
    method: str = "raster"  # the render's: raster, splat or mixed (each job has its own)
    prepass: PrepassSpec = field(default_factory=PrepassSpec)
    raster: RasterSpec = field(default_factory=RasterSpec)
    lambert: bool = True
    seed: int = 0
    threads: int = 1
    packet: int = 256
    cells_per_unit: int = 256
    n_layers: int = 1
    # angle-dependent reflectance tables: (rows, 2, samples) Rs and Rp at cosines
    # linspace(0, 1, samples) (jobs' reflect_rows index the rows); None: no table
    reflectance: np.ndarray | None = None
    # iris transmission texture (h, w) in [0, 1], row 0 at +y, over the iris circle's square
    texture: np.ndarray | None = None

    @property
    def n_lambda(self) -> int:
        return int(self.rgb.shape[0]) if self.rgb.ndim == 2 else 0

    def config(self) -> dict:
        """The scalar fields as the native renderer's config dictionary."""
        g, i, p, r = self.grid, self.iris, self.prepass, self.raster
        return {"width": g.width, "height": g.height, "pixel_mm": g.pixel_mm,
                "blades": i.blades, "iris_rotation": i.rotation_rad,
                "stop_radius": i.stop_radius, "has_stop": i.has_stop,
                "domain_radius": self.domain_radius, "aperture_area": self.aperture_area,
                **asdict(p), **asdict(r),
                "lambert": self.lambert,
                "seed": self.seed, "threads": self.threads, "packet": self.packet,
                "cells_per_unit": self.cells_per_unit, "n_layers": self.n_layers,
                "n_paths": self.n_paths, "n_lambda": self.n_lambda}

    def check(self, kernel_shapes, jobs: bool = True) -> RenderPlan:
        """Check every field and index; ``kernel_shapes[i]`` is (inputs, outputs) of kernel
        i of the module (``jobs=False``: not the jobs and tables, already checked in an
        equal plan). Returns self; raises OptionError naming the first bad field."""
        g = self.grid
        _require(_is_int(g.width) and 1 <= g.width <= 16384, "grid.width must be 1..16384")
        _require(_is_int(g.height) and 1 <= g.height <= 16384, "grid.height must be 1..16384")
        _require(math.isfinite(g.pixel_mm) and g.pixel_mm > 0, "grid.pixel_mm must be > 0")
        i = self.iris
        _require(_is_int(i.blades) and (i.blades == 0 or 3 <= i.blades <= 64),
                 "iris.blades must be 0 or 3..64")
        _require(math.isfinite(i.rotation_rad), "iris.rotation_rad must be finite")
        _require(math.isfinite(i.stop_radius) and i.stop_radius > 0,
                 "iris.stop_radius must be > 0")
        for name in ("domain_radius", "aperture_area"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value > 0, f"{name} must be > 0")
        p = self.prepass
        _require(_is_int(p.coarse) and 1 <= p.coarse <= 128 and _is_int(p.fine)
                 and 1 <= p.fine <= 32 and p.coarse * p.fine <= 2048,
                 "prepass grid sizes must be coarse 1..128, fine 1..32, coarse * fine <= 2048")
        _require(_is_int(p.scan) and 2 <= p.scan <= 1024, "prepass.scan must be 2..1024")
        _require(all(math.isfinite(v) and v >= 0 for v in (p.coarse_margin_mm,
                                                           p.fine_margin_mm)),
                 "prepass margins must be >= 0")
        r = self.raster
        _require(_is_int(r.max_depth) and 0 <= r.max_depth <= 8,
                 "raster.max_depth must be 0..8")
        _require(all(math.isfinite(v) and v > 0 for v in (r.max_cell_px, r.max_bend_px,
                                                          r.max_density, r.edge_cell_px,
                                                          r.splat_cell_px))
                 and math.isfinite(r.splat_area_px) and r.splat_area_px >= 0,
                 "raster thresholds must be positive and finite")
        _require(self.method in (*METHODS, "mixed"),
                 f"method must be one of {', '.join(METHODS)} or mixed")
        _require(_is_int(self.threads) and 1 <= self.threads <= 1024, "threads must be 1..1024")
        _require(_is_int(self.packet) and 1 <= self.packet <= 1 << 20, "packet must be 1..2^20")
        _require(_is_int(self.cells_per_unit) and self.cells_per_unit >= 1,
                 "cells_per_unit must be >= 1")
        _require(_is_int(self.n_layers) and 1 <= self.n_layers <= 256, "n_layers must be 1..256")
        _require(_is_int(self.seed) and 0 <= self.seed < 2**63, "seed must be 0..2^63-1")
        _require(_is_int(self.n_paths) and 0 <= self.n_paths <= len(self.jobs),
                 "n_paths must be 0..the number of jobs (every path has a job)")
        self._check_arrays()
        if jobs:
            self._check_tables()
            self._check_jobs(kernel_shapes)
        return self

    @property
    def reflect_rows(self) -> int:
        return 0 if self.reflectance is None else int(self.reflectance.shape[0])

    def _check_tables(self) -> None:
        t = self.reflectance
        if t is not None:
            _require(isinstance(t, np.ndarray) and t.ndim == 3 and t.shape[1] == 2
                     and 2 <= t.shape[2] <= 65536,
                     "reflectance must be a (rows, 2, samples) array with 2..65536 samples")
            _require(bool(np.isfinite(t).all() and (t >= 0).all() and (t <= 1).all()),
                     "reflectance values must be finite and in [0, 1]")
        x = self.texture
        if x is not None:
            _require(isinstance(x, np.ndarray) and x.ndim == 2 and min(x.shape) >= 2
                     and max(x.shape) <= 8192, "texture must be a 2-D array, 2..8192 each way")
            _require(bool(np.isfinite(x).all() and (x >= 0).all() and (x <= 1).all()),
                     "texture values must be finite and in [0, 1]")

    def _check_arrays(self) -> None:
        for name, arr, dtype in (("jobs", self.jobs, JOB_DTYPE),
                                 ("emitters", self.emitters, EMITTER_DTYPE),
                                 ("probes", self.probes, PROBE_DTYPE)):
            _require(isinstance(arr, np.ndarray) and arr.dtype == dtype and arr.ndim == 1,
                     f"{name} must be a 1-D array of {name[:-1]} records")
        n_e, n_l = len(self.emitters), self.n_lambda
        _require(n_l >= 1 and self.rgb.shape == (n_l, 3) and np.isfinite(self.rgb).all(),
                 "rgb must be a finite (wavelengths, 3) array")
        _require(self.spectra.shape == (n_e, n_l) and np.isfinite(self.spectra).all(),
                 "spectra must be a finite (emitters, wavelengths) array")
        e = self.emitters
        if n_e:
            _require(bool(((e["group"] >= 0) & (e["group"] < n_e)).all()),
                     "emitters.group must be 0..emitters - 1")
            d2 = e["dx"] ** 2 + e["dy"] ** 2
            _require(bool(np.isfinite(d2).all() and (d2 < 1.0).all()),
                     "emitters: directions must be finite with dx^2 + dy^2 < 1")
            _require(bool(np.isfinite(e["jx"]).all() and np.isfinite(e["jy"]).all()
                          and (e["jx"] >= 0).all() and (e["jy"] >= 0).all()),
                     "emitters: footprints must be finite and >= 0")
            _require(bool(((e["cos_in"] >= 0) & (e["cos_in"] <= 1)).all()),
                     "emitters.cos_in must lie in [0, 1]")
            _require(bool((e["samples"] >= 0).all()), "emitters.samples must be >= 0")
            _require(bool(((e["role"] >= 0) & (e["role"] <= 2)).all()),
                     "emitters.role must be 0, 1 or 2")
        groups = int(e["group"].max()) + 1 if n_e else 1
        q = self.probes
        _require(bool(((q["group"] >= 0) & (q["group"] < groups)).all()),
                 "probes.group names no emitter group")
        _require(bool(np.isfinite(q["dx"]).all() and np.isfinite(q["dy"]).all()),
                 "probes must be finite")

    def _check_jobs(self, kernel_shapes) -> None:
        n_k = len(kernel_shapes)
        for j, b in enumerate(self.jobs):
            at = f"jobs[{j}]"
            k = int(b["kernel"])
            _require(-1 <= k < n_k, f"{at}.kernel {k} names no kernel of the module")
            n_in, n_out = int(b["n_inputs"]), int(b["n_outputs"])
            if k >= 0:
                _require(tuple(kernel_shapes[k]) == (n_in, n_out),
                         f"{at}: {n_in} inputs / {n_out} outputs differ from kernel {k}'s "
                         f"{tuple(kernel_shapes[k])}")
            _require(n_in in (4, 5), f"{at} needs 4 or 5 kernel inputs")
            _require(4 <= n_out <= 256, f"{at}.n_outputs must be 4..256")
            _require(math.isfinite(b["wavelength_nm"]) and b["wavelength_nm"] > 0,
                     f"{at}.wavelength_nm must be > 0")
            _require(0 <= b["lambda_index"] < self.n_lambda, f"{at}.lambda_index out of range")
            _require(math.isfinite(b["transmission"]) and b["transmission"] >= 0,
                     f"{at}.transmission must be >= 0")
            _require(0 <= b["path_id"] < self.n_paths, f"{at}.path_id out of range")
            _require(0 <= b["layer"] < self.n_layers, f"{at}.layer out of range")
            _require(0 <= b["method"] < len(METHODS), f"{at}.method must be 0 (splat) or 1 "
                     "(raster)")
            for name in ("out_x", "out_y", "out_dx", "out_dy"):
                _require(0 <= b[name] < n_out, f"{at}.{name} outside the kernel's outputs")
            _require(b["jac"] == -1 or 0 <= b["jac"] <= n_out - 4,
                     f"{at}.jac outside the kernel's outputs")
            n_s, n_r = int(b["n_stops"]), int(b["n_rims"])
            _require(0 <= n_s <= MAX_STOPS, f"{at}.n_stops must be 0..{MAX_STOPS}")
            _require(0 <= n_r <= MAX_RIMS, f"{at}.n_rims must be 0..{MAX_RIMS}")
            cols = [*b["stop_cols"][:2 * n_s], *b["rim_cols"][:n_r]]
            _require(all(0 <= c < n_out for c in cols),
                     f"{at}: a stop or rim column lies outside the kernel's outputs")
            r2 = b["rim_r2"][:n_r]
            _require(bool(np.isfinite(r2).all() and (r2 > 0).all()), f"{at}.rim_r2 must be > 0")
            n_f = int(b["n_reflect"])
            _require(0 <= n_f <= MAX_REFLECTIONS, f"{at}.n_reflect must be 0..{MAX_REFLECTIONS}")
            _require(all(0 <= c < n_out for c in b["cos_cols"][:n_f]),
                     f"{at}: a cosine column lies outside the kernel's outputs")
            _require(all(0 <= r < self.reflect_rows for r in b["reflect_rows"][:n_f]),
                     f"{at}.reflect_rows names no reflectance table row")
