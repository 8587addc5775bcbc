"""A lens designer's view of a ranking: each ghost's reflecting surfaces, its share of the
ghost energy, and a contact sheet of every ghost's image.

Takes a :class:`~.ranking.GhostRanking` and the lens it was rendered with; returns table rows
(:func:`ranking_rows`) and writes the sheet (:func:`ghost_sheet`): one tile per ghost at the
ranking resolution, brightest first, all at the exposure a render of them all gets (the
ghosts' bright pixels near the tone curve's shoulder), so a tile's brightness is the
ghost's; each tile is labelled with its rank, its surfaces and its share in percent.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..lens.model import Lens
from .exposure import auto_exposure_ev
from .images import tone_map, write_png
from .sheet import label, tile_sheet

__all__ = ["ghost_sheet", "ranking_rows", "surface_text"]


def surface_text(lens: Lens, index: int) -> str:
    """``S10 R -56.7 N-SK16/air``: a surface's index, radius and the media on either side."""
    s = lens.surfaces[index]
    radius = "flat" if math.isinf(s.radius) else f"R {s.radius:+.1f}"
    return f"S{index} {radius} {lens.medium_before(index).name}/{s.medium.name}"


def ranking_rows(lens: Lens, ranking) -> list[dict]:
    """One row per ranked ghost: rank, ghost, the surfaces it reflects at (in order), share of
    the ghost energy, peak relative to the brightest ghost's peak, Fresnel estimate and the
    rank that estimate alone would give."""
    by_fresnel = sorted(ranking.ghosts, key=lambda g: -g.fresnel)
    fresnel_rank = {g.path: i + 1 for i, g in enumerate(by_fresnel)}
    top_peak = max((g.peak for g in ranking.ghosts), default=0.0) or 1.0
    return [{"rank": i + 1, "ghost": g.path,
             "surfaces": " then ".join(surface_text(lens, s) for s in g.path),
             "share": g.share, "peak": g.peak / top_peak, "energy": g.energy,
             "fresnel": g.fresnel, "fresnel_rank": fresnel_rank[g.path]}
            for i, g in enumerate(ranking.ghosts)]


def ghost_sheet(ranking, out: str | Path, columns: int = 6) -> Path:
    """Write the contact sheet of every ranked ghost's image to ``out`` (PNG)."""
    images = list(ranking.images.values())
    total = sum(images) if images else None
    ev = auto_exposure_ev(total, total) if images else 0.0
    tiles = []
    for i, g in enumerate(ranking.ghosts):
        tile = tone_map(ranking.images[g.path], 2.0 ** ev)
        label(tile, f"{i + 1}: {','.join(map(str, g.path))} {100 * g.share:.1f}%")
        tiles.append(tile)
    return write_png(out, tile_sheet(tiles, columns))
