"""A render session: one lens kept warm for many frames of moving point lights.

Takes a lens and render settings; keeps what the lights do not change (the loaded lens, the
kernel module, per setting the coated and stopped lens, paths, layers, reflectance tables,
jobs and iris texture; starburst patterns are cached by :mod:`.array_cache`) and renders
point lights against them:
a frame runs only the lights' plan, the native render and the starburst placement.
Changing the f-stop, blades, iris rotation or coating builds a new setup from the same
kernel module (one kernel set serves every f-number; blades are the plan's iris; a coating
changes only tables and transmissions); settings that change the kernels look the module up
again. The image of a frame is the image :func:`flaregen.render_scene` gives for the same
lens, lights and settings (the same stages, :mod:`.stages`).

Each frame's ``stats`` carry its split: ``python_seconds`` (everything but the native
call), ``native_seconds`` (its wall time) and the native thread-seconds
(``kernel_seconds``, ``tree_seconds``, ``raster_seconds``, ``accumulate_seconds``).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import fields, replace

from ..errors import OptionError
from ..lens import load_lens
from .default_source import DEFAULT_LIGHT, DEFAULT_SCENE, default_scene_source
from .scene import PointLight, emitters_from_lights
from .stages.jobs import RenderSetup, render_setup
from .stages.kernels import scene_kernels
from .stages.layers import ranked_passes
from .stages.lights import lights_text, prepared_render
from .stages.optics import scene_optics
from .stages.outputs import assemble, finish_pass
from .stages.run import run_native
from .stages.values import RenderResult, RenderSettings, checked

__all__ = ["Session"]

SETUPS_KEPT = 8  # setups (f-stop, blades, coating, ...) a session keeps
# settings that change neither the kernels nor the paths a setup draws
NOT_KERNEL = ("width", "height", "fstop", "blades", "iris_rotation_deg", "coating", "starburst",
              "threads", "seed", "iris_texture", "dust", "gamut_fix", "layers", "raster",
              "restrict_pupil", "packet", "samples", "threshold", "cluster_px", "lambert")


class Session:
    """Renders frames of point lights through one lens (see the module docstring).

    ``Session()`` is the default scene (:data:`~flaregen.render.default_source.DEFAULT_SCENE`)
    and ``Session.render()`` lights it with its default light; ``Session(lens, settings,
    **options)`` any lens, with :class:`RenderSettings` fields as ``options``.
    """

    def __init__(self, lens=None, settings: RenderSettings | None = None, *,
                 lenient: bool = False, progress: bool = False, **options):
        if lens is None:
            scene = {k: v for k, v in DEFAULT_SCENE.items() if k != "lens"}
            settings = settings or RenderSettings(**scene)
            lens = DEFAULT_SCENE["lens"]
        self.settings = checked(settings, options)
        if self.settings.per_light or self.settings.piecewise:
            raise OptionError("a session renders every light with one kernel set; per-light "
                              "and piecewise kernels are fitted for each light")
        self.lens = load_lens(lens, lenient=lenient)
        source = default_scene_source(self.lens)
        self.default_light = source if isinstance(source, PointLight) else DEFAULT_LIGHT
        self.progress = progress
        self._setups: OrderedDict = OrderedDict()
        self._modules: dict = {}

    def render(self, lights=None, **changes) -> RenderResult:
        """One frame: ``lights`` (a PointLight or a list; None: the default light) with the
        session's settings, ``changes`` (RenderSettings fields) overriding them for this
        frame."""
        t_start = time.perf_counter()
        settings = checked(self.settings, changes) if changes else self.settings
        lights = [self.default_light] if lights is None else lights
        lights = [lights] if isinstance(lights, PointLight) else list(lights)
        if not lights or not all(isinstance(s, PointLight) for s in lights):
            raise OptionError("a session renders point lights: give a PointLight or a list")
        fresh = settings not in self._setups
        setup = self._setup(settings)
        emitters = emitters_from_lights(setup.lens, lights)
        prepared = prepared_render(setup, emitters, lights, lights_text(lights),
                                   check_jobs=fresh)
        (prepared,), t_rank = ranked_passes([prepared], settings, self.progress)
        t_native = time.perf_counter()
        layers, raw = run_native(prepared, progress=self.progress)
        native = time.perf_counter() - t_native
        passes = [finish_pass(prepared, layers, raw)]
        times = {"setup_seconds": t_native - t_start, "native_seconds": native,
                 **({"ranking_seconds": t_rank} if t_rank is not None else {})}
        result = assemble(passes, settings, times, t_start)
        result.stats["python_seconds"] = result.stats["wall_seconds"] - native
        return result

    def _setup(self, settings: RenderSettings) -> RenderSetup:
        """The cached setup of ``settings`` (built on first use, from a cached module)."""
        if settings in self._setups:
            self._setups.move_to_end(settings)
            return self._setups[settings]
        optics = scene_optics(self.lens, settings)
        probe = emitters_from_lights(optics.lens, [self.default_light])
        kernel_key = (replace(settings, **{f.name: getattr(RenderSettings(), f.name)
                                           for f in fields(RenderSettings)
                                           if f.name in NOT_KERNEL}), tuple(optics.paths))
        setup = render_setup(scene_kernels(optics, probe, self.progress,
                                           self._modules.get(kernel_key)))
        self._modules[kernel_key] = setup.module
        self._setups[settings] = setup
        while len(self._setups) > SETUPS_KEPT:
            self._setups.popitem(last=False)
        return setup
