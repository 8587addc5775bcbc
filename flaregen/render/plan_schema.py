"""The render plan's schema: every field that a range checks, its type and that range, once.

:data:`CONFIG` lists the plan's checked scalars by their path (the same in
:class:`~flaregen.render.plan.RenderPlan` and in the core's ``Plan``); :data:`TABLES` lists
the columns of its structured arrays (jobs, emitters, probes), whose numpy dtypes are made
here. Both checks read it: :meth:`RenderPlan.check` interprets it, and
``cpp_runtime/fg_plan_fields.hpp`` (the core's ``check_plan_fields``) is generated from it by
:mod:`flaregen.render.plan_cpp` (``python -m flaregen.render.plan_cpp`` rewrites it; a test
fails while the committed header is stale). A fault gives the same message in both:
``render plan: <field> must be <accepted>, got <value>``, rows named ``jobs[3].layer``.

A bound is a number or a :class:`Ref`: a quantity of the plan (:data:`QUANTITIES`) or another
column of the same row, minus an offset. An array column checks only its first
``count`` elements (another column of the row times a factor).

Not ranges, so hand-written once in each language (``plan.py`` and ``fg_plan.hpp``), after
the fields: ``prepass.coarse * prepass.fine <= 2048``, an emitter's dx^2 + dy^2 < 1, a job's
inputs and outputs equal to its kernel's, the shapes and values of ``rgb``, ``spectra``, the
reflectance table and the iris texture; in Python only, the render's ``method`` (a name the
core never sees) and the arrays' dtypes (the core reads columns by name).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionError

__all__ = ["BLADES", "CONFIG", "MAX_REFLECTIONS", "MAX_RIMS", "MAX_STOPS", "METHODS",
           "QUANTITIES", "TABLES", "Column", "Ints", "Reals", "Ref", "check_blades",
           "table_dtype"]

MAX_STOPS = 8         # stop crossings of one path (a 4-bounce ghost has at most 5)
MAX_RIMS = 32         # vignetting rims clipped per path (exact mode: every event)
MAX_REFLECTIONS = 6   # reflections of one ghost (the deepest family enumerated)
METHODS = ("splat", "raster")


@dataclass(frozen=True)
class Ref:
    """A bound read from the plan: quantity or same-row column ``name`` plus ``offset``."""

    name: str
    offset: int = 0

    def __str__(self) -> str:
        if not self.offset:
            return self.name
        return f"{self.name} {'-' if self.offset < 0 else '+'} {abs(self.offset)}"


Bound = int | Ref | None


@dataclass(frozen=True)
class Ints:
    """Integers in one of ``spans`` ((low, high), None: unbounded); ``labels`` name values."""

    spans: tuple[tuple[Bound, Bound], ...]
    labels: tuple[tuple[int, str], ...] = ()

    def __str__(self) -> str:
        names = dict(self.labels)

        def span(lo, hi) -> str:
            if lo == hi:
                return f"{lo} ({names[lo]})" if lo in names else str(lo)
            return f">= {lo}" if hi is None else f"{lo}..{hi}"

        parts = [span(lo, hi) for lo, hi in self.spans]
        return parts[0] if len(parts) == 1 else f"{', '.join(parts[:-1])} or {parts[-1]}"

    def holds(self, v, resolve=None):
        """Whether ``v`` (a number or an array) is accepted; ``resolve(name)`` is the value
        of the quantity or column a :class:`Ref` bound names."""
        def bound(b):
            return resolve(b.name) + b.offset if isinstance(b, Ref) else b

        ok = False
        for lo, hi in self.spans:
            inside = v >= bound(lo)
            if hi is not None:
                inside = inside & (v <= bound(hi))
            ok = ok | inside
        return ok

    def accepts(self, v) -> bool:
        """Whether the Python value ``v`` is an integer accepted with constant bounds."""
        is_int = isinstance(v, int | np.integer) and not isinstance(v, bool)
        return is_int and bool(self.holds(v))


@dataclass(frozen=True)
class Reals:
    """Finite reals above ``low`` (``open_low``: strictly) and below ``high``."""

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False

    def __str__(self) -> str:
        def num(x) -> str:
            return f"{x:g}"
        if self.low is not None and self.high is not None:
            return (f"in {'(' if self.open_low else '['}{num(self.low)}, {num(self.high)}"
                    f"{')' if self.open_high else ']'}")
        if self.low is not None:
            return f"finite and {'>' if self.open_low else '>='} {num(self.low)}"
        if self.high is not None:
            return f"finite and {'<' if self.open_high else '<='} {num(self.high)}"
        return "finite"

    def holds(self, v, resolve=None):
        """Whether ``v`` (a number or an array) is accepted."""
        ok = np.isfinite(v)
        if self.low is not None:
            ok = ok & ((v > self.low) if self.open_low else (v >= self.low))
        if self.high is not None:
            ok = ok & ((v < self.high) if self.open_high else (v <= self.high))
        return ok


@dataclass(frozen=True)
class Column:
    """A checked field: ``path`` (a scalar's, or a column's name), numpy ``dtype``, what it
    ``accept``\\ s (None: unchecked), ``shape`` elements per row (0: one) of which the first
    ``count`` = (column, factor) are checked."""

    path: str
    dtype: str
    accept: Ints | Reals | None = None
    shape: int = 0
    count: tuple[str, int] | None = None
    refs: tuple[str, ...] = field(default=(), init=False)

    def __post_init__(self) -> None:
        spans = self.accept.spans if isinstance(self.accept, Ints) else ()
        names = tuple(b.name for s in spans for b in s if isinstance(b, Ref))
        object.__setattr__(self, "refs", names)


def _int(lo: Bound, hi: Bound) -> Ints:
    return Ints(((lo, hi),))


POSITIVE = Reals(0.0, open_low=True)
NON_NEGATIVE = Reals(0.0)
FINITE = Reals()
BLADES = Ints(((0, 0), (3, 64)), labels=((0, "round"),))

# plan quantities that bounds name, as C++ expressions over the core's Plan `p`;
# Python reads the RenderPlan attribute of the same name (n_kernels: the kernel shapes given)
QUANTITIES = {
    "n_kernels": "kernels",
    "n_jobs": "static_cast<long long>(p.jobs.size())",
    "n_emitters": "static_cast<long long>(p.emitters.size())",
    "n_groups": "static_cast<long long>(p.n_groups())",
    "n_lambda": "static_cast<long long>(p.n_lambda)",
    "n_paths": "static_cast<long long>(p.n_paths)",
    "n_layers": "static_cast<long long>(p.n_layers)",
    "n_reflect_rows": "static_cast<long long>(p.reflect_rows())",
}

CONFIG = (
    Column("grid.width", "i4", _int(1, 16384)),
    Column("grid.height", "i4", _int(1, 16384)),
    Column("grid.pixel_mm", "f8", POSITIVE),
    Column("iris.blades", "i4", BLADES),
    Column("iris.rotation_rad", "f8", FINITE),
    Column("iris.stop_radius", "f8", POSITIVE),
    Column("domain_radius", "f8", POSITIVE),
    Column("aperture_area", "f8", POSITIVE),
    Column("prepass.coarse", "i4", _int(1, 128)),
    Column("prepass.fine", "i4", _int(1, 32)),
    Column("prepass.coarse_margin_mm", "f8", NON_NEGATIVE),
    Column("prepass.fine_margin_mm", "f8", NON_NEGATIVE),
    Column("prepass.scan", "i4", _int(2, 1024)),
    Column("raster.max_depth", "i4", _int(0, 8)),
    Column("raster.max_cell_px", "f8", POSITIVE),
    Column("raster.max_bend_px", "f8", POSITIVE),
    Column("raster.max_density", "f8", POSITIVE),
    Column("raster.edge_cell_px", "f8", POSITIVE),
    Column("raster.outside_cell_px", "f8", POSITIVE),
    Column("raster.splat_area_px", "f8", NON_NEGATIVE),
    Column("raster.splat_cell_px", "f8", POSITIVE),
    Column("seed", "u8", _int(0, 2**63 - 1)),
    Column("threads", "i4", _int(1, 1024)),
    Column("packet", "i8", _int(1, 1 << 20)),
    Column("cells_per_unit", "i8", _int(1, None)),
    Column("n_layers", "i4", _int(1, 256)),
    Column("n_paths", "i4", _int(0, Ref("n_jobs"))),
)

_COLUMN = _int(0, Ref("n_outputs", -1))
TABLES = {
    "emitters": (
        Column("dx", "f8", Reals(-1.0, 1.0, True, True)),
        Column("dy", "f8", Reals(-1.0, 1.0, True, True)),
        Column("jx", "f8", NON_NEGATIVE),
        Column("jy", "f8", NON_NEGATIVE),
        Column("cos_in", "f8", Reals(0.0, 1.0)),
        Column("group", "i4", _int(0, Ref("n_emitters", -1))),
        Column("samples", "i8", _int(0, None)),
        # 0 every job uses the emitter; 1 splat jobs only; 2 raster jobs only (a cluster)
        Column("role", "i4", _int(0, 2)),
    ),
    "probes": (
        Column("dx", "f8", FINITE),
        Column("dy", "f8", FINITE),
        Column("group", "i4", _int(0, Ref("n_groups", -1))),
    ),
    "jobs": (
        Column("kernel", "i4", _int(-1, Ref("n_kernels", -1))),  # -1: the exact tracer
        Column("n_inputs", "i4", Ints(((4, 4), (5, 5)))),
        Column("n_outputs", "i4", _int(4, 256)),
        Column("wavelength_nm", "f8", POSITIVE),
        Column("lambda_index", "i4", _int(0, Ref("n_lambda", -1))),
        Column("transmission", "f8", NON_NEGATIVE),
        Column("path_id", "i4", _int(0, Ref("n_paths", -1))),
        Column("layer", "i4", _int(0, Ref("n_layers", -1))),
        Column("method", "i4", Ints(tuple((i, i) for i in range(len(METHODS))),
                                    labels=tuple(enumerate(METHODS)))),
        Column("probe", "i4"),  # nonzero: the pre-pass probes this job's kernel
        Column("out_x", "i4", _COLUMN),
        Column("out_y", "i4", _COLUMN),
        Column("out_dx", "i4", _COLUMN),
        Column("out_dy", "i4", _COLUMN),
        # first of 4 columns d(x, y)/d(x_in, y_in); -1: none
        Column("jac", "i4", Ints(((-1, -1), (0, Ref("n_outputs", -4))))),
        Column("n_stops", "i4", _int(0, MAX_STOPS)),
        Column("stop_cols", "i4", _COLUMN, 2 * MAX_STOPS, ("n_stops", 2)),
        Column("n_rims", "i4", _int(0, MAX_RIMS)),
        Column("rim_cols", "i4", _COLUMN, MAX_RIMS, ("n_rims", 1)),
        Column("rim_r2", "f8", POSITIVE, MAX_RIMS, ("n_rims", 1)),
        Column("n_reflect", "i4", _int(0, MAX_REFLECTIONS)),
        Column("cos_cols", "i4", _COLUMN, MAX_REFLECTIONS, ("n_reflect", 1)),
        Column("reflect_rows", "i4", _int(0, Ref("n_reflect_rows", -1)), MAX_REFLECTIONS,
               ("n_reflect", 1)),
    ),
}


def table_dtype(table: str) -> np.dtype:
    """The numpy structured dtype of ``table``'s rows."""
    return np.dtype([(c.path, c.dtype, (c.shape,)) if c.shape else (c.path, c.dtype)
                     for c in TABLES[table]])


def check_blades(value, name: str = "blades") -> int:
    """``value`` as an iris blade count, or an OptionError naming ``name`` and the rule."""
    if not BLADES.accepts(value):
        raise OptionError(f"{name} must be {BLADES}, got {value!r}")
    return int(value)
