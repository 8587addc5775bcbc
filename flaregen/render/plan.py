"""The render plan: what Python hands the native renderer, typed and checked once.

:class:`RenderPlan` is frozen. Its scalar configuration is a few small frozen dataclasses;
its jobs, emitters and probes are numpy structured arrays (:data:`JOB_DTYPE`,
:data:`EMITTER_DTYPE`, :data:`PROBE_DTYPE`, made from :mod:`.plan_schema`;
``cpp_runtime/render.hpp`` reads them by these names). :meth:`RenderPlan.check` refuses
every bad value with an :class:`~flaregen.errors.OptionError` naming the field, its value
and what is accepted, before any native call, with the message the core's ``check_plan``
(``cpp_runtime/fg_plan.hpp``) gives for the same fault: each field's range comes from the
schema, what relates fields is written here and there. Derived values (half extents) are
computed, never passed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import OptionError
from . import plan_schema as schema
from .plan_schema import MAX_REFLECTIONS, MAX_RIMS, MAX_STOPS, METHODS

__all__ = ["EMITTER_DTYPE", "JOB_DTYPE", "MAX_REFLECTIONS", "MAX_RIMS", "MAX_STOPS", "METHODS",
           "PROBE_DTYPE",
           "IrisSpec", "PrepassSpec", "RasterSpec", "RenderPlan", "SensorGrid", "empty_jobs"]

JOB_DTYPE = schema.table_dtype("jobs")
EMITTER_DTYPE = schema.table_dtype("emitters")
PROBE_DTYPE = schema.table_dtype("probes")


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
    exhaustive: bool = False


@dataclass(frozen=True)
class RasterSpec:
    """Quadtree refinement limits of the raster method (see ``cpp_runtime/fg_raster.hpp``).

    A cell crossed by an edge is refined while the edge bends by more than ``max_bend_px``
    across it and down to ``edge_cell_px``; the bend bounds the edge's error, so 6 px cells
    (and 64 px cells where nothing bends) draw the default scene as 3 px (32 px) cells did
    (ghosts: cosine 0.999996, energy +2e-5 at 960 px; both equally close to a render with
    1 px edge cells) with 0.40 of the triangles. A straight edge does not refine its cell
    (the triangles anti-alias it per pixel), and a cell outside at all its samples, yet
    excluded by no single constraint, is dropped once its image spans ``outside_cell_px``:
    at 960 px that draws the default scene's ghosts with 0.37 of the triangles (L1 change
    2.2e-4, against 3.0e-3 between 6 px and 1 px edge cells). Where neither the map bends
    nor the irradiance departs from linear, a cell may span ``max_cell_px`` = 128 px: against
    a render with 8 px cells, 1.5 px edge cells and a 0.05 px bend, six scenes of four lenses
    are as close as with 64 px (default scene L1 3.9e-4 against 3.7e-4, cosine unchanged at
    1 - 9e-7) with 0.83 of the triangles (0.53 at f/2.8), and the interactive frame costs
    0.8 of its time."""

    max_depth: int = 6
    max_cell_px: float = 128.0
    max_bend_px: float = 0.25
    max_density: float = 0.004
    edge_cell_px: float = 6.0
    outside_cell_px: float = 24.0
    splat_area_px: float = 1.0
    splat_cell_px: float = 0.75


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise OptionError(f"render plan: {what}")


def _text(v) -> str:
    """A value as the core prints it (17 significant digits)."""
    if isinstance(v, int | np.integer) and not isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return "nan" if math.isnan(v) else f"{float(v):.17g}"
    return repr(v)


def _refuse(name: str, column: schema.Column, value) -> None:
    raise OptionError(f"render plan: {name} must be {column.accept}, got {_text(value)}")


def _check_scalar(column: schema.Column, value, quantity) -> None:
    if isinstance(column.accept, schema.Ints):
        ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    else:
        ok = isinstance(value, int | float | np.integer | np.floating) and \
            not isinstance(value, bool)
    if not (ok and column.accept.holds(value, quantity)):
        _refuse(column.path, column, value)


def _column_faults(c: schema.Column, rows: np.ndarray, quantity) -> np.ndarray:
    """Where column ``c`` of ``rows`` is out of its range: (rows, elements) booleans."""
    def values(column: str) -> np.ndarray:
        v = rows[column]
        return (v.astype(np.int64) if v.dtype.kind in "iu" else v).reshape(len(rows), -1)

    def resolve(ref: str):
        return values(ref) if ref in rows.dtype.names else quantity(ref)

    bad = ~c.accept.holds(values(c.path), resolve)
    if c.count:
        counter, factor = c.count
        bad &= np.arange(c.shape) < np.clip(values(counter) * factor, 0, c.shape)
    return bad


def _check_table(name: str, rows: np.ndarray, quantity) -> None:
    """The first row (then column, then element) of ``rows`` out of its range, refused as
    the core's loop over rows refuses it."""
    columns = [c for c in schema.TABLES[name] if c.accept is not None] if len(rows) else []
    first = None  # (row, column order, element)
    for order, c in enumerate(columns):
        bad = _column_faults(c, rows, quantity)
        if not bad.any():
            continue
        r = int(np.argmax(bad.any(axis=1)))
        if first is None or r < first[0]:
            first = (r, order, int(np.argmax(bad[r])))
    if first is not None:
        r, order, k = first
        c = columns[order]
        if c.shape:
            _refuse(f"{name}[{r}].{c.path}[{k}]", c, rows[c.path][r, k])
        _refuse(f"{name}[{r}].{c.path}", c, rows[c.path][r])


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

    @property
    def n_jobs(self) -> int:
        return len(self.jobs)

    @property
    def n_emitters(self) -> int:
        return len(self.emitters)

    @property
    def n_groups(self) -> int:
        """Pre-pass groups of lights: the emitters' largest group + 1 (at least 1)."""
        return max(int(self.emitters["group"].max()) + 1, 1) if len(self.emitters) else 1

    @property
    def n_reflect_rows(self) -> int:
        return 0 if self.reflectance is None else int(self.reflectance.shape[0])

    def check(self, kernel_shapes, jobs: bool = True) -> RenderPlan:
        """Check every field and index; ``kernel_shapes[i]`` is (inputs, outputs) of kernel
        i of the module (``jobs=False``: not the jobs and tables, already checked in an
        equal plan). Returns self; raises OptionError naming the first bad field, in the
        order the core's ``check_plan`` finds it: the schema's fields (:mod:`.plan_schema`),
        then what relates fields."""
        self._check_fields(kernel_shapes, jobs)
        self._check_relations()
        if jobs:
            self._check_tables()
            self._check_kernels(kernel_shapes)
        return self

    def _check_fields(self, kernel_shapes, jobs: bool) -> None:
        """The arrays' dtypes, then each field of the schema in the core's order."""
        for name, arr, dtype in (("jobs", self.jobs, JOB_DTYPE),
                                 ("emitters", self.emitters, EMITTER_DTYPE),
                                 ("probes", self.probes, PROBE_DTYPE)):
            _require(isinstance(arr, np.ndarray) and arr.dtype == dtype and arr.ndim == 1,
                     f"{name} must be a 1-D array of {name[:-1]} records")

        def quantity(name: str) -> int:
            return len(kernel_shapes) if name == "n_kernels" else getattr(self, name)

        for column in schema.CONFIG:
            value = self
            for part in column.path.split("."):
                value = getattr(value, part)
            _check_scalar(column, value, quantity)
        for table in ("emitters", "probes", "jobs") if jobs else ("emitters", "probes"):
            _check_table(table, getattr(self, table), quantity)

    def _check_relations(self) -> None:
        """What relates fields: the render's method, the pre-pass grid, the arrays' shapes
        and the emitters' directions."""
        _require(self.method in (*METHODS, "mixed"),
                 f"method must be one of {', '.join(METHODS)} or mixed, got {self.method!r}")
        cells = self.prepass.coarse * self.prepass.fine
        _require(cells <= 2048, f"prepass.coarse * prepass.fine must be <= 2048, got {cells}")
        n_e, n_l = len(self.emitters), self.n_lambda
        _require(n_l >= 1 and self.rgb.shape == (n_l, 3) and np.isfinite(self.rgb).all(),
                 "rgb must be a finite (wavelengths, 3) array")
        _require(self.spectra.shape == (n_e, n_l) and np.isfinite(self.spectra).all(),
                 "spectra must be a finite (emitters, wavelengths) array")
        e = self.emitters
        outside = e["dx"] * e["dx"] + e["dy"] * e["dy"] >= 1.0
        if outside.any():
            i = int(np.argmax(outside))
            _require(False, f"emitters[{i}]: dx^2 + dy^2 must be < 1, got dx "
                     f"{_text(e['dx'][i])}, dy {_text(e['dy'][i])}")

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

    def _check_kernels(self, kernel_shapes) -> None:
        """Each job's inputs and outputs are its kernel's (the exact tracer's: any)."""
        k = self.jobs["kernel"]
        named = np.flatnonzero(k >= 0)
        if not len(named):
            return
        shapes = np.asarray(kernel_shapes, dtype=np.int64).reshape(-1, 2)
        own = np.stack([self.jobs["n_inputs"], self.jobs["n_outputs"]], axis=1)
        differ = (shapes[k[named]] != own[named]).any(axis=1)
        if differ.any():
            j = int(named[np.argmax(differ)])
            (n_in, n_out), (k_in, k_out) = own[j], shapes[k[j]]
            _require(False, f"jobs[{j}]: {n_in} inputs / {n_out} outputs differ from kernel "
                     f"{k[j]}'s {k_in} / {k_out}")
