"""The stages of a render, in order, each a function of the previous stage's frozen value.

- :mod:`.values`: :class:`RenderSettings` (checked once, at the entry point) and
  :class:`RenderResult`.
- :mod:`.optics`: settings and lens -> :class:`~.optics.Optics` (the lens as rendered, the
  lens its kernels serve, the paths, the wavelengths).
- :mod:`.kernels`: optics and emitters -> :class:`~.kernels.Kernels` (the kernel module, the
  paths it serves, their methods and layers).
- :mod:`.jobs`: kernels -> :class:`~.jobs.RenderSetup` (the job table, reflectance tables,
  iris texture: what the lights do not change).
- :mod:`.lights`: a setup and its lights -> :class:`~.lights.PreparedRender` (the checked
  :class:`~flaregen.render.plan.RenderPlan`).
- :mod:`.run`: a prepared render -> its layers and raw statistics (the native call).
- :mod:`.outputs`: the passes' layers -> :class:`RenderResult` (starbursts, gamut fix,
  metadata).

:mod:`.layers` names the layers and restricts a prepared render to ranked ghosts;
:func:`flaregen.render.driver.render_scene` runs the stages as a straight line.
"""
