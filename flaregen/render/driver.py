"""The render driver: lens + light sources + settings in, HDR flare layers out.

The stages (:mod:`.stages`, each a function of the previous stage's frozen value) run as a
straight line: settings checked once (:func:`~.stages.values.checked`), optics and paths
(:func:`~.stages.optics.scene_optics`, which computes the wavelengths), the source's
emitters, kernels (:func:`~.stages.kernels.scene_kernels`: compiled and cached under the
lens's optical content), jobs (:func:`~.stages.jobs.render_setup`), the checked plan
(:func:`~.stages.lights.prepared_render`), the ranking render when the settings rank ghosts
(:func:`~.stages.layers.ranked_passes`), the native call (:func:`~.stages.run.run_native`),
outputs (:func:`~.stages.outputs.finish_pass`, :func:`~.stages.outputs.assemble`: the
seed's gamut fix per layer). With ``exact=True`` the same renderer runs the exact tracer
natively instead of the kernels (for validation; no kernel is built).

Image frame: columns along sensor +x, rows downwards along sensor -y; the image spans the
sensor's width (``width`` pixels) and ``height`` pixels of the same pitch. Pixel values are
the light's power deposited per pixel (times the Lambert cosine of the arriving ray, the
seed's term, unless ``lambert=False``), with a light's power entering the lens's full
aperture (its entrance disc as the lens file gives it) equal to its intensity (RGB) times
cos(theta_in): rays are drawn from the whole domain disc (``Lens.domain_radius``, every ray
that can cross the front element) at that power per unit area, and the stop and rims clip
them, so stopping down (``fstop``) only makes the stop smaller.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import OptionError
from .scene import PointLight
from .stages.jobs import RenderSetup, render_setup
from .stages.kernels import scene_kernels
from .stages.layers import ranked_passes, ranked_render
from .stages.lights import PreparedRender, light_plan, prepared_render, scene_emitters, scene_source
from .stages.optics import render_paths, scene_lenses, scene_optics
from .stages.outputs import assemble, finish_pass
from .stages.run import run_native
from .stages.values import RenderResult, RenderSettings, checked

__all__ = ["PreparedRender", "RenderResult", "RenderSettings", "RenderSetup", "assemble",
           "finish_pass", "light_plan", "prepare_checked", "prepare_render", "ranked_passes",
           "ranked_render",
           "render_image", "render_paths", "render_scene", "run_native", "scene_lenses"]


def prepare_render(lens, source=None, settings: RenderSettings | None = None,
                   progress: bool = False, lenient: bool = False, module=None,
                   **options) -> PreparedRender:
    """The stages up to the native call (see the module docstring); the plan is checked.
    ``module``: an already built kernel module of this lens and these settings (e.g. one
    shipped to a worker) instead of looking it up or building it."""
    return prepare_checked(lens, source, checked(settings, options), progress, lenient, module)


def prepare_checked(lens, source, settings: RenderSettings, progress: bool = False,
                    lenient: bool = False, module=None) -> PreparedRender:
    """:func:`prepare_render` with ``settings`` already checked (by
    :func:`~.stages.values.checked`)."""
    source, source_name, plate_size = scene_source(source, settings)
    optics = scene_optics(lens, settings, lenient, plate_size)
    emitters, source_text = scene_emitters(optics.lens, source, settings, source_name)
    setup = render_setup(scene_kernels(optics, emitters, progress, module))
    return prepared_render(setup, emitters, source, source_text)


def render_scene(lens, source=None, settings: RenderSettings | None = None,
                 progress: bool = False, lenient: bool = False, module=None,
                 **options) -> RenderResult:
    """Render a flare; returns the image with its layers, metadata and statistics.

    Args:
        lens: a Lens or a lens name / path.
        source: None (the lens's default scene: the bundled spot for the seed's doublet, a
            point light otherwise), PointLight(s), an EXR path or an (H, W, 3) array.
        settings: a :class:`RenderSettings`; keyword ``options`` override its fields.
        progress: show progress on stderr.
        lenient: load a lens file leniently (see :func:`flaregen.load_lens`).
        module: the built kernel module to use (see :func:`prepare_render`).
    """
    t_start = time.perf_counter()
    settings = checked(settings, options)
    # one pass, or per-light kernels for each of several point lights
    prepared = [prepare_checked(lens, one, settings, progress, lenient, module)
                for one in _one_by_one(source, settings, module)]
    prepared, t_rank = ranked_passes(prepared, settings, progress)
    passes, t_setup, t_native = [], time.perf_counter() - t_start, 0.0
    for p in prepared:
        t1 = time.perf_counter()
        layers, raw = run_native(p, progress=progress)
        t_native += time.perf_counter() - t1
        passes.append(finish_pass(p, layers, raw))
    times = {"setup_seconds": t_setup, "native_seconds": t_native,
             **({"ranking_seconds": t_rank} if t_rank is not None else {})}
    return assemble(passes, settings, times, t_start)


def _one_by_one(source, settings: RenderSettings, module) -> list:
    """The sources of a render's passes: per-light kernels serve one point light, so several
    point lights render one by one (their layers add up); anything else is one pass."""
    several = (isinstance(source, (list, tuple)) and len(source) > 1
               and all(isinstance(s, PointLight) for s in source))
    if not ((settings.per_light or settings.piecewise) and not settings.exact and several):
        return [source]
    if module is not None:
        raise OptionError("a per-light render of several lights builds one kernel module per "
                          "light; it cannot take a prebuilt module")
    return [[light] for light in source]


def render_image(lens, source=None, **options) -> np.ndarray:
    """Render a flare and return the (H, W, 3) float32 linear-sRGB image.

    ``options`` are :class:`RenderSettings` fields (width, height, wavelengths, bounces,
    degree, form, samples, blades, ghosts_only, exact, method, prune, seed, ...).
    """
    return render_scene(lens, source, **options).image
