"""Stage 3, jobs: :class:`~.kernels.Kernels` in, :class:`RenderSetup` out: one job per path
and wavelength (its kernel's output columns, Fresnel transmission, layer, method), the
reflectance tables of angle-dependent coatings and the iris texture: the part of a render
that its lights do not change (for point lights)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ...errors import OptionError
from ...ghosts import path_transmission
from ...kernels import kernel_name
from ...lens.model import Lens
from ...outputs import OutputSpec, Role, render_outputs
from ...path import path_events
from ..exact import exact_outputs
from ..plan import METHODS, empty_jobs
from ..reflectance import ReflectanceTables, reflectance_tables
from ..spectrum import channel_weights
from ..texture import iris_texture
from .kernels import Kernels
from .optics import Optics
from .values import RenderSettings

__all__ = ["RenderSetup", "job_table", "render_setup"]


@dataclass(frozen=True, eq=False)
class RenderSetup:
    """The optics, kernel module, paths and layers of a render with its jobs (and their
    reflectance tables), the method (``mixed`` when paths differ) and the iris texture.
    :func:`~.lights.light_plan` adds the lights."""

    optics: Optics
    module: object
    paths: list
    layer_names: list[str]
    jobs: np.ndarray
    method: str
    tables: ReflectanceTables | None
    texture: np.ndarray | None

    @property
    def lens(self) -> Lens:
        return self.optics.lens

    @property
    def settings(self) -> RenderSettings:
        return self.optics.settings

    @cached_property
    def kernel_shapes(self) -> list[tuple[int, int]]:
        """Each kernel's (inputs, outputs), as :meth:`~..plan.RenderPlan.check` takes them
        (once per setup: a session's frame would spend 0.5 ms on them)."""
        return [(k.n_inputs, k.n_outputs) for k in self.module.kernels]

    @cached_property
    def channel_weights(self) -> np.ndarray:
        """The wavelengths' (L, 3) RGB weights (:func:`~..spectrum.channel_weights`), read
        only: once per setup, not per frame."""
        weights = channel_weights(self.optics.wavelengths)
        weights.flags.writeable = False
        return weights

    @cached_property
    def spectra_of_rgb(self) -> np.ndarray:
        """The pseudo-inverse of :attr:`channel_weights`, which turns RGB into spectra
        (:func:`~..spectrum.rgb_to_spectra`), read only."""
        inverse = np.linalg.pinv(self.channel_weights)
        inverse.flags.writeable = False
        return inverse


def render_setup(kernels: Kernels) -> RenderSetup:
    """The jobs, tables and texture of ``kernels``."""
    k, o = kernels, kernels.optics
    s, wls = o.settings, o.wavelengths
    tables = reflectance_tables(o.lens, k.paths, wls) if s.fresnel == "angle" else None
    jobs = job_table(o.lens, k.paths, wls, s, k.module, k.layer_of, k.jacobian, tables)
    jobs["method"] = [METHODS.index(k.methods[p]) for p in jobs["path_id"]]
    method = k.methods[0] if len(set(k.methods)) == 1 else "mixed"
    return RenderSetup(o, k.module, k.paths, k.layer_names, jobs, method, tables,
                       iris_texture(s.iris_texture, s.dust, s.seed))


def _kernel_outputs(index: dict, path, settings: RenderSettings, n_stop: int, n_events: int,
                    jacobian: bool, cosines: tuple[int, ...]):
    """The outputs a path's kernels must have, with the rims their generation chose (read
    back from the kernel by the names the naming module gives each event's rim)."""
    first = index[kernel_name(path, None if settings.layout == "spectral" else 0)]
    present = set(first.outputs)
    rims = tuple(e for e in range(n_events) if OutputSpec(Role.RIM_R2, e).name in present)
    return render_outputs(n_stop, rims, jacobian, incidence=cosines), rims


def job_table(lens: Lens, paths: list, wls: np.ndarray, settings: RenderSettings, module,
              layer_of: tuple[int, ...], jacobian: bool,
              tables: ReflectanceTables | None) -> np.ndarray:
    """One job per path and wavelength: its kernel's output columns, Fresnel transmission
    (with ``tables``: of the refractions only, the reflections' rows and cosine columns),
    layer, and whether the pre-pass probes it (first, middle and last wavelength)."""
    probed = {0, len(wls) // 2, len(wls) - 1}
    jobs = empty_jobs(len(paths) * len(wls))
    index = {k.name: k for k in module.kernels} if module is not None else {}
    stop = lens.stop_index
    factors: dict = {}  # the events' Fresnel factors, shared by the paths
    row = 0
    for path_id, path in enumerate(paths):
        events = path_events(lens, path)
        n_stop = sum(1 for ev in events if ev.surface == stop)
        cosines = () if tables is None else tables.events[path_id]
        if settings.exact:
            outputs, rim_events = exact_outputs(lens, path, incidence=tables is not None)
        else:
            outputs, rim_events = _kernel_outputs(index, path, settings, n_stop, len(events),
                                                  jacobian, cosines)
        transmission = np.atleast_1d(
            path_transmission(lens, path, wls, factors=factors) if tables is None
            else tables.transmission[path_id])
        names = tuple(o.name for o in outputs)  # the same for each wavelength of the path
        col = {(o.role.value, o.index): i for i, o in enumerate(outputs)}
        for li, wl in enumerate(wls):
            b = jobs[row]
            if settings.exact:
                b["kernel"] = -1
            else:
                wl_index = None if settings.layout == "spectral" else li
                kernel = index[kernel_name(path, wl_index)]
                if tuple(kernel.outputs) != names:
                    raise OptionError(f"kernel {kernel.name!r} has outputs {kernel.outputs}; "
                                      f"this render needs {names}")
                b["kernel"] = kernel.index
            b["n_inputs"] = 5 if settings.layout == "spectral" and not settings.exact else 4
            b["n_outputs"] = len(outputs)
            b["wavelength_nm"], b["lambda_index"] = float(wl), li
            b["transmission"] = float(transmission[li])
            b["path_id"], b["layer"], b["probe"] = path_id, layer_of[path_id], li in probed
            b["out_x"], b["out_y"] = col[("x", 0)], col[("y", 0)]
            b["out_dx"], b["out_dy"] = col[("dx", 0)], col[("dy", 0)]
            b["jac"] = col.get(("jacobian", 0), -1)
            b["n_stops"] = n_stop
            for k in range(n_stop):
                b["stop_cols"][2 * k] = col[("stop_x", k)]
                b["stop_cols"][2 * k + 1] = col[("stop_y", k)]
            b["n_rims"] = len(rim_events)
            for m, e in enumerate(rim_events):
                b["rim_cols"][m] = col[("rim_r2", e)]
                b["rim_r2"][m] = lens.surfaces[events[e].surface].semi_aperture ** 2
            b["n_reflect"] = len(cosines)
            for m, e in enumerate(cosines):
                b["cos_cols"][m] = col[("cos_i", e)]
                b["reflect_rows"][m] = tables.rows[path_id][li][m]
            row += 1
    return jobs
