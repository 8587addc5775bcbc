"""Accuracy of a polynomial system against the exact tracer, on the sensor.

Takes a :class:`~flaregen.poly.PolySystem` (its lens, path and wavelength come from its
``info`` unless given); returns an :class:`AccuracyReport` with the max and RMS distance, in
micrometres and sensor pixels, between the polynomial's and the exact tracer's sensor
positions over domain rays that pass every aperture and the stop and land on the sensor.
Samples are drawn with a seed of their own (not the refit's), so a refitted system is measured
on rays it was not fitted to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .domain import landing_samples
from .errors import FitError, OptionError
from .path import path_label, reflections_of
from .poly.system import PolySystem

__all__ = ["ACCURACY_SEED", "AccuracyReport", "measure_accuracy", "sensor_error"]

ACCURACY_SEED = 1_000_003


@dataclass(frozen=True)
class AccuracyReport:
    """Sensor-plane error of one system (positions; directions are not included)."""

    ghost: tuple[int, ...] | None
    degree: int
    terms: int
    samples: int
    drawn: int
    landing_fraction: float
    max_um: float
    rms_um: float
    max_px: float
    rms_px: float

    @property
    def path(self) -> str:
        return path_label(self.ghost)

    def __repr__(self) -> str:
        return (f"AccuracyReport({self.path}, degree {self.degree}, {self.terms} terms: max "
                f"{self.max_um:.4g} um / {self.max_px:.3g} px, rms {self.rms_um:.3g} um / "
                f"{self.rms_px:.3g} px over {self.samples} landing rays)")


def sensor_error(system: PolySystem, inputs: np.ndarray, exact: np.ndarray,
                 outputs: np.ndarray | None = None) -> np.ndarray:
    """Distance (mm) between the system's (x, y) (``outputs`` if given, e.g. a compiled
    kernel's, else ``system.evaluate(inputs)``) and the exact sensor positions."""
    xi, yi = system.output_index("x"), system.output_index("y")
    got = system.evaluate(inputs) if outputs is None else np.asarray(outputs, dtype=float)
    return np.hypot(got[:, xi] - exact[:, 0], got[:, yi] - exact[:, 1])


def measure_accuracy(system: PolySystem, lens=None, ghost="auto", wavelength_nm="auto",
                     samples: int = 20000, seed: int = ACCURACY_SEED) -> AccuracyReport:
    """Max and RMS sensor error of ``system`` against the exact tracer."""
    lens = lens if lens is not None else system.info.lens
    if lens is None:
        raise OptionError("measure_accuracy needs the lens (the system does not name one)")
    ghost = system.info.ghost if ghost == "auto" else ghost
    wl = system.info.wavelength_nm if wavelength_nm == "auto" else wavelength_nm
    if wl is None and "lambda" not in system.inputs:
        raise OptionError("the system has no lambda input; give wavelength_nm")
    data = landing_samples(lens, ghost, wl, samples, seed)
    if data.count == 0:
        raise FitError(f"no domain ray of path {ghost} lands on the sensor "
                       f"({data.drawn} drawn); nothing to measure")
    err_mm = sensor_error(system, data.inputs, data.exact)
    pixel = lens.sensor.pixel_mm
    max_mm, rms_mm = float(err_mm.max()), float(np.sqrt(np.mean(err_mm**2)))
    return AccuracyReport(ghost=reflections_of(ghost), degree=system.degree, terms=system.terms,
                          samples=data.count, drawn=data.drawn,
                          landing_fraction=data.landing_fraction, max_um=max_mm * 1e3,
                          rms_um=rms_mm * 1e3, max_px=max_mm / pixel, rms_px=rms_mm / pixel)
