"""Where a system's error is: statistics on the fixed held-out rays and an error map.

Takes any evaluator of raw inputs (a PolySystem, a PiecewiseSystem, a compiled kernel) and a
held-out set (:func:`flaregen.fitdata.heldout`); returns the max with p99.9 and RMS beside it
(:class:`ErrorStats`, in sensor pixels), and :func:`error_map`: the max error per bin of the
domain radius (r / R) against the field (|d| / sin(field)), the sensor radius of the worst
rays, and how close they pass to a rim (the largest ratio of hit radius to semi-aperture
along the path), so a report can say which pupil and direction region holds the error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..lens.model import Lens
from ..path import path_events

__all__ = ["ErrorMap", "ErrorStats", "error_map", "error_stats", "seam_steps_px",
           "sensor_errors_px"]


@dataclass(frozen=True)
class ErrorStats:
    """Sensor-position error (px) over ``rays`` held-out landing rays."""

    rays: int
    max_px: float
    p999_px: float
    rms_px: float

    def __str__(self) -> str:
        return f"max {self.max_px:.4g} px, p99.9 {self.p999_px:.4g}, rms {self.rms_px:.3g}"


def sensor_errors_px(system, data, lens: Lens) -> np.ndarray:
    """Per held-out ray the distance (px) between ``system``'s (x, y) and the exact ones."""
    got = system.evaluate(data.inputs)
    xi, yi = system.output_index("x"), system.output_index("y")
    return np.hypot(got[:, xi] - data.exact[:, 0], got[:, yi] - data.exact[:, 1]) / \
        lens.sensor.pixel_mm


def error_stats(err_px: np.ndarray) -> ErrorStats:
    if not len(err_px):
        return ErrorStats(0, 0.0, 0.0, 0.0)
    return ErrorStats(len(err_px), float(err_px.max()), float(np.percentile(err_px, 99.9)),
                      float(np.sqrt(np.mean(err_px**2))))


@dataclass(frozen=True)
class ErrorMap:
    """Max error (px) per (domain radius bin, field bin); the worst rays' whereabouts."""

    pupil_edges: np.ndarray
    field_edges: np.ndarray
    max_px: np.ndarray  # (pupil bins, field bins); NaN where no ray falls
    worst: np.ndarray  # rows: error px, r/R, azimuth deg, |d|/sin f, sensor r mm, rim ratio

    def lines(self) -> list[str]:
        out = ["max px by domain radius r/R (rows) and field |d|/sin(field) (columns):",
               "   r/R  " + " ".join(f"{a:.1f}-{b:.1f}".rjust(8) for a, b in zip(
                   self.field_edges[:-1], self.field_edges[1:], strict=True))]
        for i, (a, b) in enumerate(zip(self.pupil_edges[:-1], self.pupil_edges[1:],
                                       strict=True)):
            cells = " ".join("       -" if np.isnan(v) else f"{v:8.3g}" for v in self.max_px[i])
            out.append(f"{a:.1f}-{b:.1f} {cells}")
        out.append("worst rays: err px, r/R, azimuth deg, |d|/sin f, sensor r mm, max rim ratio")
        out += ["  " + " ".join(f"{v:8.3f}" for v in row) for row in self.worst]
        return out


def error_map(lens: Lens, ghost, data, err_px: np.ndarray, bins: int = 5,
              worst: int = 8) -> ErrorMap:
    """The :class:`ErrorMap` of errors ``err_px`` on held-out ``data`` (with hits)."""
    r = np.hypot(data.inputs[:, 0], data.inputs[:, 1]) / lens.domain_radius
    f = np.hypot(data.inputs[:, 2], data.inputs[:, 3]) / lens.field_sine
    edges = np.linspace(0.0, 1.0, bins + 1)
    pi = np.clip(np.digitize(r, edges) - 1, 0, bins - 1)
    fi = np.clip(np.digitize(f, edges) - 1, 0, bins - 1)
    grid = np.full((bins, bins), np.nan)
    np.fmax.at(grid, (pi, fi), err_px)
    radii = np.array([lens.surfaces[ev.surface].semi_aperture for ev in path_events(lens, ghost)])
    ratio = np.max(np.hypot(data.hits[..., 0], data.hits[..., 1]) / radii, axis=1)
    top = np.argsort(err_px)[::-1][:worst]
    rows = np.column_stack([err_px[top], r[top],
                            np.degrees(np.arctan2(data.inputs[top, 1], data.inputs[top, 0])),
                            f[top], np.hypot(data.exact[top, 0], data.exact[top, 1]),
                            ratio[top]])
    return ErrorMap(edges, edges, grid, rows)


def seam_steps_px(system, data, lens: Lens, band: float = 0.05) -> np.ndarray:
    """The step (px) a :class:`~flaregen.poly.piecewise.PiecewiseSystem` makes across its
    piece faces: for every held-out ray within ``band`` of a cell width of a grid face whose
    far side is another piece, the distance between the (x, y) of its own piece and of the
    piece across the face, both evaluated at the ray."""
    x = np.asarray(data.inputs[:, :4], dtype=float)
    own = system.piece_of(x)
    lo, hi, cells = np.asarray(system.lo), np.asarray(system.hi), np.asarray(system.cells)
    width = (hi - lo) / cells
    xi, yi = system.output_index("x"), system.output_index("y")
    steps = []
    for v in np.nonzero(cells > 1)[0]:
        pos = (x[:, v] - lo[v]) / width[v]
        frac = pos - np.floor(pos)
        side = np.where(frac < 0.5, -1.0, 1.0)
        near = np.minimum(frac, 1.0 - frac) < band
        moved = x.copy()
        moved[:, v] += side * band * width[v] * 2.0
        other = system.piece_of(moved)
        rows = np.nonzero(near & (other != own))[0]
        for p, q in set(zip(own[rows].tolist(), other[rows].tolist(), strict=True)):
            sel = rows[(own[rows] == p) & (other[rows] == q)]
            a = system.pieces[p].evaluate(x[sel])
            b = system.pieces[q].evaluate(x[sel])
            steps.append(np.hypot(a[:, xi] - b[:, xi], a[:, yi] - b[:, yi]))
    out = np.concatenate(steps) if steps else np.zeros(0)
    return out / lens.sensor.pixel_mm
