"""PiecewiseSystem: polynomial pieces over boxes of the input domain, picked by a grid lookup.

A partition of the (raw) input box ``lo..hi`` into a regular grid of ``cells`` per input (one
cell along an input that is never split); ``table`` maps every grid cell to the piece that
covers it, so a ray finds its piece without a branch: per split input one subtract, one
multiply, a truncation and a clamp, then one table load (an offset into a block of
coefficient sets). Each piece is an ordinary :class:`~flaregen.poly.system.PolySystem` with
its own normalisation (the piece's box mapped to [-1, 1]), so pieces of one exponent structure
share one compiled unit and differ only in their coefficient blocks.

Rays outside ``lo..hi`` take the piece of the nearest cell (the clamp).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .system import PolySystem

__all__ = ["SELECT_OPS_PER_INPUT", "PiecewiseSystem"]

SELECT_OPS_PER_INPUT = 5  # subtract, multiply, truncate, clamp (min, max); plus an index FMA


@dataclass(frozen=True, eq=False)
class PiecewiseSystem:
    """Pieces of one set of inputs and outputs over a grid-indexed partition.

    Attributes:
        pieces: one PolySystem per piece (same inputs, outputs and roles).
        lo, hi: per input the raw bounds of the lookup grid.
        cells: per input the number of grid cells (powers of two; 1 if never split).
        table: int array of shape ``cells``: the piece of every cell.
        boxes: (P, n_inputs, 2) raw bounds of every piece (for reports and seam checks).
        split: the inputs the partition may split (structure: systems of one split and piece
            structure share a compiled unit whatever their grids); default those with cells.
    """

    pieces: tuple[PolySystem, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    cells: tuple[int, ...]
    table: np.ndarray
    boxes: np.ndarray
    split: tuple[int, ...] = ()

    def __post_init__(self):
        first = self.pieces[0]
        for p in self.pieces[1:]:
            if p.inputs != first.inputs or p.outputs != first.outputs:
                raise InputError("every piece needs the same inputs and outputs")
        n = first.n_inputs
        if not (len(self.lo) == len(self.hi) == len(self.cells) == n):
            raise InputError(f"lo, hi and cells need one entry per input ({n})")
        table = np.ascontiguousarray(self.table, dtype=np.int32)
        if table.shape != tuple(self.cells) or table.min() < 0 or table.max() >= len(
                self.pieces):
            raise InputError(f"table must have shape {tuple(self.cells)} with piece indices "
                             f"0..{len(self.pieces) - 1}")
        table.setflags(write=False)
        object.__setattr__(self, "table", table)
        split = tuple(int(v) for v in self.split) or tuple(
            v for v, c in enumerate(self.cells) if c > 1)
        if any(c > 1 and v not in split for v, c in enumerate(self.cells)):
            raise InputError(f"cells {self.cells} split inputs outside split={split}")
        object.__setattr__(self, "split", split)

    @property
    def split_dims(self) -> tuple[int, ...]:
        """The inputs the grid lookup reads (at least one)."""
        return self.split or (0,)

    @property
    def inputs(self) -> tuple[str, ...]:
        return self.pieces[0].inputs

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.pieces[0].outputs

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def n_pieces(self) -> int:
        return len(self.pieces)

    @property
    def terms_per_piece(self) -> int:
        """Terms over all outputs of the largest piece (what one ray evaluates)."""
        return max(p.terms for p in self.pieces)

    @property
    def degree(self) -> int:
        return max(p.degree for p in self.pieces)

    @property
    def split_inputs(self) -> tuple[str, ...]:
        return tuple(name for name, c in zip(self.inputs, self.cells, strict=True) if c > 1)

    @property
    def structures(self) -> int:
        """Distinct exponent structures among the pieces (compiled units needed)."""
        return len({tuple(e.tobytes() for e in p.exponents) for p in self.pieces})

    @property
    def select_ops(self) -> int:
        """FP/integer operations per ray to find its piece."""
        return SELECT_OPS_PER_INPUT * len(self.split_dims) + 1

    def map_pieces(self, fn) -> PiecewiseSystem:
        """The same partition with ``fn(piece)`` as every piece."""
        from dataclasses import replace

        return replace(self, pieces=tuple(fn(p) for p in self.pieces))

    def piece_of(self, x: np.ndarray) -> np.ndarray:
        """The piece index of every raw input row (N, n_inputs)."""
        x = np.asarray(x, dtype=np.float64)
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        cells = np.asarray(self.cells)
        with np.errstate(invalid="ignore"):
            idx = np.floor((x - lo) * (cells / (hi - lo)))
        idx = np.clip(np.nan_to_num(idx), 0, cells - 1).astype(np.intp)
        return self.table[tuple(idx.T)]

    def evaluate(self, x, dtype=np.float64) -> np.ndarray:
        """Outputs (N, n_outputs) at raw inputs ``x`` (N, n_inputs), each ray by its piece."""
        x = np.asarray(x, dtype=np.float64)
        which = self.piece_of(x)
        out = np.empty((len(x), len(self.outputs)), dtype=dtype)
        order = np.argsort(which, kind="stable")
        bounds = np.searchsorted(which[order], np.arange(len(self.pieces) + 1))
        for p, system in enumerate(self.pieces):
            rows = order[bounds[p]:bounds[p + 1]]
            if len(rows):
                out[rows] = system.evaluate(x[rows], dtype=dtype)
        return out

    def output_index(self, name: str) -> int:
        return self.pieces[0].output_index(name)

    def __repr__(self) -> str:
        return (f"PiecewiseSystem({self.n_pieces} pieces over {', '.join(self.split_inputs)}"
                f" of {self.inputs}; {self.terms_per_piece} terms each, degree {self.degree})")
