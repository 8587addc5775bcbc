"""Normal-incidence against angle-dependent coatings: the same scene rendered both ways.

Takes a lens and scenes (light, f-stop, coating); renders each ghost into its own layer with
``fresnel="normal"`` and ``fresnel="angle"`` and returns, per scene and model, the ghosts'
hue spread (:mod:`.hue`) and the relative change of the ghosts' total power, plus the two
ghost images for a side-by-side picture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..render.driver import render_scene
from ..render.hue import ghost_colours
from ..render.scene import PointLight
from ..settings import MAX_LAYERS

__all__ = ["SCENES", "CoatingScene", "coating_rows"]


@dataclass(frozen=True)
class CoatingScene:
    label: str
    light: PointLight
    fstop: float | None
    coating: str = "mixed"


SCENES = (CoatingScene("default: f/11, light 5,2.5 deg", PointLight(5.0, 2.5), 11.0),
          CoatingScene("open: f/4, light 9,5 deg", PointLight(9.0, 5.0), 4.0))


def coating_rows(lens, scenes=SCENES, width: int = 480, degree: int = 5, progress=None):
    """Rows per scene and model, and per scene the (normal, angle) ghost images."""
    rows, images = [], []
    for scene in scenes:
        pair = []
        for model in ("normal", "angle"):
            if progress:
                progress(f"{scene.label}, {model} incidence")
            result = render_scene(lens, scene.light, width=width, degree=degree,
                                  fstop=scene.fstop, coating=scene.coating, fresnel=model,
                                  ghosts_only=True, layers=MAX_LAYERS, blades=6)
            ghosts = [v for k, v in result.layers.items() if k.startswith("ghost_")]
            colours = ghost_colours(ghosts)
            pair.append(result.image)
            rows.append({"scene": scene.label, "model": model, "ghosts": len(colours.hues_deg),
                         "across_std_deg": colours.across_std_deg,
                         "within_median_deg": colours.median_within_deg,
                         "median_saturation": float(np.median(colours.saturations)),
                         "power": float(result.image.sum())})
        images.append(tuple(pair))
    return rows, images
