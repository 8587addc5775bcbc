"""A render's layers: the primary image, the brightest ghosts one by one, the rest. Named
from the Fresnel estimate when the kernels are chosen (:func:`layer_names`), renamed and the
ghosts restricted from the ranking render's order when the settings ask for it
(:func:`ranked_passes`)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ...ghosts import path_transmission
from ...kernels import selection
from ...lens.model import Lens
from ..plan import METHODS
from ..ranking import rank_prepared
from .values import RenderSettings

if TYPE_CHECKING:
    from .lights import PreparedRender

__all__ = ["fresnel_order", "layer_names", "ranked_passes", "ranked_render"]


def layer_names(paths: list, order: list, count: int) -> tuple[list[str], list[int]]:
    """Layer names and each path's layer: ``primary``, then the first ``count`` ghosts of
    ``order`` (brightest first) that ``paths`` holds, then ``rest``; with count 0 just
    ``primary`` and ``ghosts``."""
    ghosts = [p for p in paths if p is not None]
    names = ["primary"]
    chosen: dict = {}
    if count > 0:
        present = set(ghosts)
        for g in [g for g in order if g in present][:count]:
            chosen[g] = len(names)
            names.append("ghost_" + "_".join(map(str, g)))
    rest = [g for g in ghosts if g not in chosen]
    if rest:
        names.append("rest" if count > 0 else "ghosts")
    layer = [0 if p is None else chosen.get(p, len(names) - 1) for p in paths]
    return names, layer


def fresnel_order(lens: Lens, paths: list) -> list:
    """The ghosts of ``paths`` by their Fresnel estimate, brightest first (the fallback
    order of layers when no ranking render ran)."""
    ghosts = [p for p in paths if p is not None]
    return sorted(ghosts, key=lambda g: -path_transmission(lens, g, 550.0))


def ranked_render(prepared: PreparedRender, order: list, keep: list | None = None,
                  count: int = 0) -> PreparedRender:
    """``prepared`` with its ghosts restricted to ``keep`` (None: all) and its layers named
    from ``order`` (the ghosts brightest first, e.g. :class:`~..ranking.GhostRanking` paths):
    the primary image, the ``count`` brightest, the rest."""
    p = prepared
    kept = set(p.paths if keep is None else keep)
    new_paths = [q for q in p.paths if q is None or q in kept]
    index = {q: i for i, q in enumerate(new_paths)}
    old_to_new = np.array([index.get(q, -1) for q in p.paths])
    jobs = p.plan.jobs[old_to_new[p.plan.jobs["path_id"]] >= 0].copy()
    jobs["path_id"] = old_to_new[jobs["path_id"]]
    names, layer_of = layer_names(new_paths, order, count)
    jobs["layer"] = np.array(layer_of)[jobs["path_id"]]
    methods = {METHODS[m] for m in jobs["method"]}
    plan = replace(p.plan, jobs=jobs, n_paths=len(new_paths), n_layers=len(names),
                   method=methods.pop() if len(methods) == 1 else "mixed")
    plan.check([(k.n_inputs, k.n_outputs) for k in p.module.kernels])
    return replace(p, plan=plan, paths=new_paths, layer_names=names)


def ranked_passes(prepared: list[PreparedRender], settings: RenderSettings,
                  progress: bool = False) -> tuple[list[PreparedRender], float | None]:
    """``prepared`` with the ghosts a ``top:N`` / ``min:F`` selection keeps and the layers
    ``settings.layers`` names, both from the ranking render of these lights (the seconds it
    took; None when nothing is ranked)."""
    word, value = selection(settings.select)
    if not (settings.layers > 0 or word in ("top", "min")):
        return prepared, None
    ranking = rank_prepared(prepared, progress=progress)
    keep = ranking.chosen(word, value) if word in ("top", "min") else None
    return ([ranked_render(p, ranking.paths, keep, settings.layers) for p in prepared],
            ranking.seconds)
