"""Adaptive piecewise least-squares fits against the exact tracer (and per-light fits).

Takes a lens, a path, a wavelength, a degree and a target error in sensor pixels; returns a
:class:`~flaregen.poly.piecewise.PiecewiseSystem` and a :class:`FitLog`. The domain is the
box of normalised inputs (x / R, y / R, dx / sin(field), dy / sin(field)) that holds the
path's landing rays; with ``direction`` (a point light's normalised (dx, dy)) only the pupil
(x, y) is fitted and split, and the pieces have zero direction exponents: a per-light kernel
is an ordinary 4-input system the renderer calls as any other.

The splitter refines only where the error is: it keeps the pieces in order of their error on
validation rays (clipped landing rays inside the piece, drawn apart from the fit rays, and the
fit rays inside it, which reach beyond the rims), and
splits the worst at its midpoint along the input whose split lowers the worse child's error
most (every candidate input is tried: the log counts which inputs paid), until every piece
is within ``target_px`` or the piece or depth limits stop it. Over positions and directions
a piece that no single split improves is split anyway (``force_split``): there the error sits
on a thin shell at the field's edge, next to a pole of the landing map beyond the landing
region (the ray leaving the last surface turns toward grazing), and every midpoint split
leaves part of the shell in both children. Each piece is a full basis of
total degree ``degree`` over the fitted inputs, least squares on the rays of its box
*expanded by* ``overlap`` of its width on every side (a blended-overlap seam treatment: two
neighbours are fitted on a common band, so they agree across their face to about the
target), in coordinates local to the piece (its box mapped to [-1, 1], well conditioned at
any depth). Fit rays extend ``margin`` beyond every rim and the stop (see
:func:`flaregen.fitdata.box_samples`), so clipping outputs stay right where the renderer clips.
A piece whose box has too few fit rays keeps its parent's polynomial. ``lawson`` rounds of
reweighting (each ray's weight times its sensor residual) move a piece's fit from least
squares toward the minimax fit: the max is what is measured.
"""

from __future__ import annotations

import heapq
import itertools
import time
import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from ..domain import LandingSamples
from ..errors import FitError, InputError
from ..lens.model import Lens
from ..outputs import OutputSpec, Role
from ..passes.refit import exact_targets
from ..poly.piecewise import PiecewiseSystem
from ..poly.system import PolySystem, SystemInfo, monomial_values, power_table
from .fitdata import box_samples, raw_scales

__all__ = ["FitLog", "fit_per_light", "fit_piecewise", "full_basis", "refit_partition"]

INPUTS = ("x", "y", "dx", "dy")
GENERAL_LAWSON = 2  # Lawson rounds per piece over positions and directions (0 per-light)
GENERAL_SAFETY = 0.5  # a 4-input piece is done below this fraction of the target (0.7 per-light)
PLAIN = tuple(OutputSpec(r) for r in (Role.X, Role.Y, Role.DX, Role.DY))


def full_basis(degree: int, active: tuple[int, ...], n_inputs: int = 4) -> np.ndarray:
    """Every monomial of total degree <= ``degree`` in the ``active`` inputs (graded)."""
    rows = []
    for d in range(degree + 1):
        for combo in itertools.combinations_with_replacement(active, d):
            e = [0] * n_inputs
            for v in combo:
                e[v] += 1
            rows.append(e)
    return np.array(rows, dtype=np.int64)


@dataclass
class _Node:
    lo: np.ndarray  # normalised box
    hi: np.ndarray
    depth: np.ndarray  # splits per input so far
    system: PolySystem
    error_px: float
    fit_rays: int
    val_rays: int
    rms_px: float = 0.0
    final: bool = False


@dataclass(frozen=True)
class FitLog:
    """How a fit went: per piece its normalised box, validation error and ray counts; which
    inputs the splitter split along; how many least-squares fits it made; seconds."""

    boxes: np.ndarray
    errors_px: np.ndarray
    fit_rays: np.ndarray
    splits: dict = field(default_factory=dict)
    fits: int = 0
    seconds: float = 0.0

    @property
    def max_error_px(self) -> float:
        return float(self.errors_px.max()) if len(self.errors_px) else 0.0


class _Fitter:
    def __init__(self, lens, ghost, wl, degree, outputs, direction, overlap, margin,
                 fit_factor, validate, seed, lawson=0, normal=False):
        self.lens, self.ghost, self.wl = lens, ghost, float(wl)
        self.direction = None if direction is None else np.asarray(direction, float)
        self.active = (0, 1) if direction is not None else (0, 1, 2, 3)
        self.exps = full_basis(degree, self.active)
        self.outputs = tuple(outputs)
        self.template = PolySystem(INPUTS, tuple(o.name for o in self.outputs),
                                   (self.exps,) * len(self.outputs),
                                   (np.zeros(len(self.exps)),) * len(self.outputs),
                                   roles=self.outputs,
                                   info=SystemInfo(lens=lens, ghost=ghost, wavelength_nm=wl))
        self.overlap, self.margin = overlap, margin
        self.n_fit = max(fit_factor * len(self.exps), 1000)
        self.n_val, self.seed, self.fits = validate, seed, 0
        self.scales = raw_scales(lens)
        self.pixel = lens.sensor.pixel_mm
        self.lawson, self.normal = lawson, normal
        names = [o.name for o in self.outputs]
        self.xy = (names.index("x"), names.index("y")) if {"x", "y"} <= set(names) else None

    def _seed(self, lo, hi, salt: int) -> int:
        return zlib.crc32(np.concatenate([lo, hi, [salt, self.seed]]).tobytes())

    def _box(self, lo, hi):
        d = len(self.active)
        return lo[:d], hi[:d]

    def samples(self, lo, hi, count, salt, margin):
        lo2, hi2 = self._box(lo, hi)
        return box_samples(self.lens, self.ghost, self.wl, lo2, hi2, count,
                           self._seed(lo2, hi2, salt), direction=self.direction, margin=margin)

    def grown(self, lo, hi):
        """The box grown by the overlap (within the domain)."""
        width = hi - lo
        return (np.maximum(lo - self.overlap * width, -1.0),
                np.minimum(hi + self.overlap * width, 1.0))

    def inside(self, data, lo, hi) -> np.ndarray:
        u = data.inputs[:, :4] / self.scales
        d = len(self.active)
        return np.all((u[:, :d] >= lo[:d]) & (u[:, :d] <= hi[:d]), axis=1)

    def pool(self, lo, hi) -> tuple:
        """Fit and validation rays of a node to share among its candidate children (twice a
        piece's count: a child's box holds about half)."""
        glo, ghi = self.grown(lo, hi)
        return (self.samples(glo, ghi, 2 * self.n_fit, 2, self.margin),
                self.samples(lo, hi, 2 * self.n_val, 3, None))

    def fit(self, lo, hi, pool=None) -> PolySystem | None:
        """Least squares on the box grown by the overlap, in the box's local coordinates
        (on the rays of ``pool`` in it if given, else on rays drawn for it)."""
        width = hi - lo
        glo, ghi = self.grown(lo, hi)
        if pool is None:
            data = self.samples(glo, ghi, self.n_fit, 0, self.margin)
        else:
            data = _subset(pool[0], self.inside(pool[0], glo, ghi))
        if data.count < 2 * len(self.exps):
            return None
        self.fits += 1
        centre, half = 0.5 * (lo + hi) * self.scales, 0.5 * width * self.scales
        offset = np.where(np.isin(np.arange(4), self.active), centre, 0.0)
        scale = np.where(np.isin(np.arange(4), self.active), half, 1.0)
        u = (data.inputs[:, :4] - offset) / scale
        a = monomial_values(power_table(u, int(self.exps.sum(axis=1).max())), self.exps)
        norms = np.linalg.norm(a, axis=0)
        norms[norms == 0.0] = 1.0
        targets = np.column_stack(exact_targets(self.template, data))
        coefs = _least_squares(a / norms, targets, self.lawson, self.xy, self.normal)
        coefs /= norms[:, None]
        return self.template.with_terms((self.exps,) * len(self.outputs), tuple(coefs.T),
                                        f"piece-fit:{data.count}", input_offset=tuple(offset),
                                        input_scale=tuple(scale))

    def error(self, system: PolySystem, lo, hi, pool=None) -> tuple[float, int, float]:
        """Max and RMS sensor error (px) of ``system`` in the box, and the validation ray
        count: on its clipped landing validation rays and on the fit rays (reaching beyond
        the rims) that fall inside it (those of ``pool`` if given)."""
        if pool is None:
            data = self.samples(lo, hi, self.n_val, 1, None)
            grown = self.samples(*self.grown(lo, hi), self.n_fit, 0, self.margin)
        else:
            data = _subset(pool[1], self.inside(pool[1], lo, hi))
            grown = pool[0]
        inside = self.inside(grown, lo, hi)
        inputs = np.concatenate([data.inputs[:, :4], grown.inputs[inside, :4]])
        exact = np.concatenate([data.exact, grown.exact[inside]])
        if not len(inputs):
            return 0.0, 0, 0.0
        got = system.evaluate(inputs)
        xi, yi = system.output_index("x"), system.output_index("y")
        err = np.hypot(got[:, xi] - exact[:, 0], got[:, yi] - exact[:, 1])
        return (float(err.max()) / self.pixel, data.count,
                float(np.sqrt(np.mean(err**2))) / self.pixel)

    def node(self, lo, hi, depth, fallback: PolySystem | None, pool=None) -> _Node | None:
        system = self.fit(lo, hi, pool) or fallback
        if system is None:
            return None
        err, n_val, rms = self.error(system, lo, hi, pool)
        return _Node(lo, hi, depth, system, err, self.n_fit, n_val, rms)


def _lawson(lawson, general: bool) -> int:
    if lawson is None:
        return GENERAL_LAWSON if general else 0
    if int(lawson) != lawson or lawson < 0:
        raise InputError(f"lawson must be a count of reweighting rounds >= 0, not {lawson!r}")
    return int(lawson)


def _subset(data: LandingSamples, rows) -> LandingSamples:
    return replace(data, inputs=data.inputs[rows], exact=data.exact[rows],
                   stop_points=data.stop_points[rows], hits=data.hits[rows],
                   cosines=data.cosines[rows])


def _least_squares(a, targets, lawson: int, xy, normal: bool) -> np.ndarray:
    """Coefficients minimising the (weighted) squared residual; ``lawson`` rounds of Lawson
    reweighting (weights times the sensor residual) move the fit toward the minimax one."""
    w = np.ones(len(a))
    for it in range(lawson + 1 if xy is not None else 1):
        sw = np.sqrt(w)[:, None]
        coefs = _solve(a * sw, targets * sw, normal)
        if it == lawson:
            break
        res = a @ coefs - targets
        r = np.hypot(res[:, xy[0]], res[:, xy[1]])
        if not r.max() > 0.0:
            break
        w = w * np.maximum(r, 1e-3 * r.max())
        w /= w.mean()
    return coefs


def _solve(a, b, normal: bool) -> np.ndarray:
    """Least squares ``a x = b``: by the normal equations if ``normal`` (the columns are
    normalised and the piece's box is mapped to [-1, 1]: well conditioned at degree <= 9),
    else, or if they are singular, by SVD."""
    if normal:
        with np.errstate(all="ignore"):
            try:
                x = np.linalg.solve(a.T @ a, a.T @ b)
            except np.linalg.LinAlgError:
                x = None
        if x is not None and np.all(np.isfinite(x)):
            return x
    return np.linalg.lstsq(a, b, rcond=None)[0]


def _root_box(fitter: _Fitter, pad: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box of the path's fit rays over the whole domain, padded."""
    lo, hi = -np.ones(4), np.ones(4)
    data = fitter.samples(lo, hi, 20_000, 7, fitter.margin)
    if data.count == 0:
        raise FitError(f"no ray of path {fitter.ghost} lands near the sensor; nothing to fit")
    u = data.inputs[:, :4] / fitter.scales
    d = len(fitter.active)
    span = u[:, :d].max(axis=0) - u[:, :d].min(axis=0)
    lo[:d] = np.maximum(u[:, :d].min(axis=0) - pad * span, -1.0)
    hi[:d] = np.minimum(u[:, :d].max(axis=0) + pad * span, 1.0)
    if fitter.direction is not None:
        lo[2:], hi[2:] = fitter.direction, fitter.direction
    return lo, hi


def _split(fitter: _Fitter, node: _Node, max_depth: int, force: bool = False,
           pooled: bool = False) -> tuple[int, list[_Node]] | None:
    """The best midpoint split of ``node`` (input, children), or None if none helps.

    ``force``: when no split lowers the worse child's max by 5 %, split anyway along the input
    whose children have the least summed mean square error (an error shell that every
    midpoint split leaves in both children, e.g. the field's edge, needs several splits)."""
    best = None
    tried = []
    pool = fitter.pool(node.lo, node.hi) if pooled else None
    for v in fitter.active:
        if node.depth[v] >= max_depth:
            continue
        mid = 0.5 * (node.lo[v] + node.hi[v])
        kids = []
        for lo_v, hi_v in ((node.lo[v], mid), (mid, node.hi[v])):
            lo, hi = node.lo.copy(), node.hi.copy()
            lo[v], hi[v] = lo_v, hi_v
            depth = node.depth.copy()
            depth[v] += 1
            kids.append(fitter.node(lo, hi, depth, node.system, pool))
        score = max(k.error_px for k in kids)
        tried.append((sum(k.rms_px**2 for k in kids), v, kids))
        if best is None or score < best[0]:
            best = (score, v, kids)
    if best is None:
        return None
    if best[0] >= 0.95 * node.error_px:
        if not force:
            return None
        best = min(tried, key=lambda t: t[0])
    return best[1], best[2]


def _assemble(fitter: _Fitter, root_lo, root_hi, leaves: list[_Node]) -> PiecewiseSystem:
    n = 4
    depth = np.max([leaf.depth for leaf in leaves], axis=0)
    cells = tuple(int(2 ** d) for d in depth)
    table = np.zeros(cells, dtype=np.int32)
    span = np.where(root_hi > root_lo, root_hi - root_lo, 1.0)
    for p, leaf in enumerate(leaves):
        a = np.rint((leaf.lo - root_lo) / span * np.array(cells)).astype(int)
        b = np.rint((leaf.hi - root_lo) / span * np.array(cells)).astype(int)
        b = np.maximum(b, a + 1)
        table[tuple(slice(a[v], b[v]) for v in range(n))] = p
    scales = fitter.scales
    lo_raw, hi_raw = root_lo * scales, root_hi * scales
    hi_raw = np.where(hi_raw > lo_raw, hi_raw, lo_raw + 1.0)  # unsplit fixed inputs
    boxes = np.stack([np.column_stack([leaf.lo * scales, leaf.hi * scales]) for leaf in leaves])
    return PiecewiseSystem(tuple(leaf.system for leaf in leaves), tuple(lo_raw),
                           tuple(hi_raw), cells, table, boxes, fitter.active)


def fit_piecewise(lens: Lens, ghost, wavelength_nm: float = 550.0, degree: int = 5,
                  target_px: float = 0.1, direction=None, outputs=PLAIN,
                  max_pieces: int = 64, max_depth: int | None = None, overlap: float = 0.1,
                  margin: float = 0.03, fit_factor: int = 8, validate: int = 10_000,
                  safety: float | None = None, seed: int = 0, lawson: int | None = None,
                  force_split: bool | None = None, shared_rays: bool | None = None
                  ) -> tuple[PiecewiseSystem, FitLog]:
    """Split and fit until every piece is within ``target_px`` (see the module docstring).

    Args:
        direction: a point light's normalised (dx / sin(field), dy / sin(field)): fit the
            pupil only (per-light); None fits positions and directions.
        outputs: the output descriptors to fit (default x, y, dx, dy; the renderer's stop and
            rim outputs are fitted the same way).
        max_pieces, max_depth: limits (max_depth: splits per input; default 6 per-light, 4).
        overlap: each piece is fitted on its box grown by this fraction of its width.
        margin: fit rays reach this fraction beyond every rim and the stop.
        fit_factor: fit rays per basis term; validate: validation rays per piece.
        safety: a piece is done when its validation max is below ``safety * target_px``
            (the max over a piece's few thousand rays underestimates the max over more;
            default 0.7 per-light, 0.5 over positions and directions, where 0.7 left (10, 6)
            at degree 7 at 0.125 px on the held-out rays and 0.5 at 0.044 px).
        lawson: rounds of Lawson reweighting per piece (toward the minimax fit; default 2
            over positions and directions, 0 per-light).
        force_split: split a piece that no midpoint split improves by 5 % anyway (default
            over positions and directions, where the error sits on a shell at the field's
            edge that every single split leaves in both children; off per-light).
        shared_rays: the candidate children of a split are fitted and validated on rays drawn
            once for their parent, and solved by Cholesky on the normal equations (default
            over positions and directions: 3x faster; per-light fits draw rays per box and
            solve by SVD, as before).
    """
    general = direction is None
    safety = (GENERAL_SAFETY if general else 0.7) if safety is None else float(safety)
    lawson = _lawson(lawson, general)
    force_split = general if force_split is None else bool(force_split)
    shared_rays = general if shared_rays is None else bool(shared_rays)
    t0 = time.perf_counter()
    fitter = _Fitter(lens, ghost, wavelength_nm, degree, outputs, direction, overlap, margin,
                     fit_factor, validate, seed, lawson, shared_rays)
    max_depth = (6 if direction is not None else 4) if max_depth is None else max_depth
    root_lo, root_hi = _root_box(fitter)
    root = fitter.node(root_lo, root_hi, np.zeros(4, dtype=int), None)
    if root is None:
        raise FitError(f"too few rays of path {ghost} land near the sensor to fit degree "
                       f"{degree}")
    splits = {INPUTS[v]: 0 for v in fitter.active}
    counter = itertools.count()
    heap = [(-root.error_px, next(counter), root)]
    done: list[_Node] = []
    while heap:
        neg, _, node = heapq.heappop(heap)
        if -neg <= safety * target_px or len(heap) + len(done) + 1 >= max_pieces:
            done.append(node)
            continue
        result = _split(fitter, node, max_depth, force_split, shared_rays)
        if result is None:
            done.append(node)
            continue
        v, kids = result
        splits[INPUTS[v]] += 1
        for kid in kids:
            heapq.heappush(heap, (-kid.error_px, next(counter), kid))
    done.sort(key=lambda n: tuple(n.lo))
    log = FitLog(np.stack([np.column_stack([n.lo, n.hi]) for n in done]),
                 np.array([n.error_px for n in done]), np.array([n.val_rays for n in done]),
                 splits, fitter.fits, time.perf_counter() - t0)
    return _assemble(fitter, root_lo, root_hi, done), log


def refit_partition(system: PiecewiseSystem, lens: Lens, ghost, wavelength_nm: float,
                    direction=None, outputs=None, overlap: float = 0.1, margin: float = 0.03,
                    fit_factor: int = 8, seed: int = 0, lawson: int | None = None
                    ) -> PiecewiseSystem:
    """The partition of ``system`` with every piece refitted at ``wavelength_nm`` (no
    splitting: the pieces of a path's wavelengths share their boxes' fitting effort; the
    pieces are fitted as :func:`fit_piecewise` fits them)."""
    first = system.pieces[0]
    degree = first.degree
    lawson = _lawson(lawson, direction is None)
    fitter = _Fitter(lens, ghost, wavelength_nm, degree, outputs or first.roles, direction,
                     overlap, margin, fit_factor, 1, seed, lawson, direction is None)
    scales = raw_scales(lens)
    pieces = []
    for piece, box in zip(system.pieces, system.boxes, strict=True):
        lo, hi = box[:, 0] / scales, box[:, 1] / scales
        pieces.append(fitter.fit(lo, hi) or piece)
    return replace(system, pieces=tuple(pieces))


def fit_per_light(lens: Lens, ghost, direction_raw, wavelength_nm: float = 550.0,
                  degree: int = 9, target_px: float = 0.1, **options):
    """The per-light fit of a light of raw direction (dx, dy) (``fit_piecewise`` over the
    pupil; ``max_pieces=1`` gives a single polynomial)."""
    d = np.asarray(direction_raw, float)[:2] / lens.field_sine
    return fit_piecewise(lens, ghost, wavelength_nm, degree, target_px, direction=d, **options)
