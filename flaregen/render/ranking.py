"""Ghosts ranked by what reaches the sensor: the energy each one deposits.

Takes prepared renders (:func:`~.driver.prepare_render`: their kernels, lights and settings);
returns a :class:`GhostRanking`, brightest first. The ranking render is the same plan at
:data:`RANK_WIDTH` pixels across (the same sensor, larger pixels), ghosts only, each ghost in
a layer of its own, in one native call (0.4 s for the 45 ghosts of the default scene at 12
wavelengths): a ghost's energy is what its layer holds, which the resolution does not change.
Lights of several passes (per-light kernels) add up. The Fresnel estimate of
:func:`flaregen.ghosts.path_transmission` (normal incidence, 550 nm) stays beside it as the
explanation: it ignores the stop, the rims and the sensor's edges, so a ghost it ranks high
may put nothing on the sensor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..ghosts import path_transmission
from ..path import path_label
from .plan import SensorGrid
from .stages.run import run_native
from .stages.values import checked

__all__ = ["RANK_WIDTH", "GhostRanking", "RankedGhost", "rank_ghosts", "rank_prepared"]

RANK_WIDTH = 160
RANK_SAMPLES = 20_000  # splat jobs of the ranking render (image sources): samples per job
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class RankedGhost:
    """One ghost: its reflections, the power it deposits on the sensor (RGB summed, light
    intensity 1), its share of all ranked ghosts' power, its brightest pixel's luminance at
    the ranking resolution and its Fresnel estimate."""

    path: tuple[int, ...]
    energy: float
    share: float
    peak: float
    fresnel: float

    def __str__(self) -> str:
        return f"{path_label(self.path)}: {100 * self.share:.1f} % of the ghost energy"


@dataclass(frozen=True, eq=False, repr=False)
class GhostRanking:
    """Ghosts brightest first, each one's image at the ranking resolution, the seconds of
    the ranking render."""

    ghosts: tuple[RankedGhost, ...]
    images: dict
    seconds: float

    @property
    def paths(self) -> list[tuple[int, ...]]:
        return [g.path for g in self.ghosts]

    def chosen(self, word: str, value: float) -> list[tuple[int, ...]]:
        """``top`` N ghosts, or those (``min``) depositing at least ``value`` times the
        brightest's energy."""
        if word == "top":
            return self.paths[:int(value)]
        top = self.ghosts[0].energy if self.ghosts else 0.0
        return [g.path for g in self.ghosts if g.energy >= value * top and g.energy > 0]

    def __repr__(self) -> str:
        head = ", ".join(f"{path_label(g.path)} {100 * g.share:.0f}%" for g in self.ghosts[:3])
        return f"GhostRanking({len(self.ghosts)} ghosts: {head}{', ...' if self.ghosts else ''})"


def ranking_plan(prepared, width: int = RANK_WIDTH):
    """The plan of ``prepared`` at ``width`` pixels across the same sensor, its ghosts only,
    ghost k of the returned list as path and layer k."""
    plan = prepared.plan
    g = plan.grid
    height = max(1, round(g.height * width / g.width))
    pixel = g.pixel_mm * g.width / width
    ghosts = [i for i, p in enumerate(prepared.paths) if p is not None]
    new_id = np.full(len(prepared.paths), -1)
    new_id[ghosts] = np.arange(len(ghosts))
    jobs = plan.jobs[new_id[plan.jobs["path_id"]] >= 0].copy()
    jobs["path_id"] = jobs["layer"] = new_id[jobs["path_id"]]
    emitters = plan.emitters.copy()
    emitters["samples"] = np.minimum(emitters["samples"], RANK_SAMPLES)
    plan = replace(plan, grid=SensorGrid(width, height, pixel), jobs=jobs, emitters=emitters,
                   n_paths=len(ghosts), n_layers=max(len(ghosts), 1),
                   prepass=replace(plan.prepass, fine_margin_mm=4.0 * pixel))
    return plan, [prepared.paths[i] for i in ghosts]


def rank_prepared(passes, width: int = RANK_WIDTH, progress: bool = False) -> GhostRanking:
    """Rank the ghosts of the prepared render(s) ``passes`` (one or a list; their lights'
    energies add up) by the ranking render's energy, brightest first (ties: the Fresnel
    estimate)."""
    passes = passes if isinstance(passes, list | tuple) else [passes]
    start = time.perf_counter()
    images: dict = {}
    for p in passes:
        plan, ghosts = ranking_plan(p, width)
        if not ghosts:
            continue
        plan.check([(k.n_inputs, k.n_outputs) for k in p.module.kernels])
        layers, _ = run_native(p, plan, progress=progress)
        for path, layer in zip(ghosts, layers, strict=True):
            images[path] = images.get(path, 0) + layer
    lens = passes[0].lens
    total = sum(float(im.sum(dtype=np.float64)) for im in images.values())
    rows = []
    for path, im in images.items():
        energy = float(im.sum(dtype=np.float64))
        rows.append(RankedGhost(path, energy, energy / total if total > 0 else 0.0,
                                float((im @ LUMINANCE).max()),
                                float(path_transmission(lens, path, 550.0))))
    rows.sort(key=lambda r: (-r.energy, -r.fresnel))
    return GhostRanking(tuple(rows), {r.path: images[r.path] for r in rows},
                        time.perf_counter() - start)


def rank_ghosts(lens, source=None, settings=None, progress: bool = False,
                lenient: bool = False, width: int = RANK_WIDTH, **options) -> GhostRanking:
    """Rank the ghosts of a render of ``lens`` lit by ``source`` with ``settings`` (as for
    :func:`~.driver.render_scene`; ``ghosts`` / ``select`` say which ghosts) by the energy
    each one deposits on the sensor."""
    from .driver import prepare_checked  # (the driver ranks through this module)

    settings = replace(checked(settings, options), width=width, height=None, layers=0,
                       starburst=0.0, per_light=False, piecewise=False)
    return rank_prepared(prepare_checked(lens, source, settings, progress, lenient), width,
                         progress)
