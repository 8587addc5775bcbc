"""The immutable lens model: surfaces, media, stop and sensor.

Conventions (the public contract): lengths in millimetres, wavelengths in nanometres; the
first vertex lies at z = 0 and light travels +z; a radius R > 0 puts the centre of curvature
behind the vertex (+z), ``math.inf`` is flat. Surface ``i``'s ``medium`` fills the space after
it (towards the sensor); the space before surface 0 is air.

A :class:`Lens` is built by :mod:`flaregen.lens.spec` from what a lens format reads
(:mod:`flaregen.lens.formats`); the builder validates the input and fixes the sensor plane (the
paraxial focus of the primary path at 550 nm unless the spec gives it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .coating import Coating
from .glass import AIR, Medium

__all__ = ["Lens", "Sensor", "Surface"]


@dataclass(frozen=True)
class Surface:
    """One spherical or flat refracting interface (or the aperture stop)."""

    radius: float
    thickness: float
    medium: Medium
    semi_aperture: float
    is_stop: bool = False
    coating: Coating | None = None

    @property
    def curvature(self) -> float:
        """1 / R (0 for a flat surface)."""
        return 0.0 if math.isinf(self.radius) else 1.0 / self.radius


@dataclass(frozen=True)
class Sensor:
    """The image plane: physical width and pixel resolution (pixels are square)."""

    width_mm: float = 36.0
    width_px: int = 1920
    height_px: int = 1080

    @property
    def height_mm(self) -> float:
        return self.width_mm * self.height_px / self.width_px

    @property
    def pixel_mm(self) -> float:
        """Pixel pitch in millimetres."""
        return self.width_mm / self.width_px

    @property
    def half_diagonal_mm(self) -> float:
        return 0.5 * math.hypot(self.width_mm, self.height_mm)


@dataclass(frozen=True)
class Lens:
    """A rotationally symmetric lens prescription with a sensor plane.

    Attributes:
        name: short name (e.g. ``"doublet"``).
        surfaces: the interfaces from the object side to the sensor.
        sensor: sensor size and resolution.
        sensor_z: z of the sensor plane (mm behind the first vertex).
        entrance_radius: the full aperture's entrance radius on the plane z = 0 as the lens file
            gives it: a light's power through that disc is its intensity times cos(theta)
            (the power convention), and a lens without a stop has its aperture there.
        field_angle_deg: half-diagonal field angle used as the direction domain.
        object_distance: distance of the object plane in front of the first vertex (inf allowed).
        efl: effective focal length at 550 nm (mm).
        description: free text; ``source``: where the prescription was read from.
    """

    name: str
    surfaces: tuple[Surface, ...]
    sensor: Sensor
    sensor_z: float
    entrance_radius: float
    field_angle_deg: float
    object_distance: float = math.inf
    efl: float = math.nan
    description: str = ""
    source: str = ""
    vertex_z: tuple[float, ...] = field(default=(), compare=False)

    def __repr__(self) -> str:
        stop = self.stop_index
        return (f"Lens({self.name[:40]!r}, {len(self.surfaces)} surfaces, EFL {self.efl:.4g} mm, "
                f"{'no stop' if stop is None else f'stop at surface {stop}'}, sensor "
                f"{self.sensor.width_mm:g} mm {self.sensor.width_px}x{self.sensor.height_px}, "
                f"field {self.field_angle_deg:.3g} deg)")

    def __post_init__(self):
        if not self.vertex_z:
            z = np.concatenate([[0.0], np.cumsum([s.thickness for s in self.surfaces[:-1]])])
            object.__setattr__(self, "vertex_z", tuple(float(v) for v in z))

    @property
    def stop_index(self) -> int | None:
        """Index of the aperture stop surface, or None."""
        for i, s in enumerate(self.surfaces):
            if s.is_stop:
                return i
        return None

    def medium_before(self, i: int) -> Medium:
        """The medium in front of surface ``i`` (object side)."""
        return AIR if i == 0 else self.surfaces[i - 1].medium

    def indices(self, wavelength_nm: float) -> np.ndarray:
        """Refractive indices of the spaces: entry 0 is the object space, entry i + 1 the
        space after surface i."""
        values = [1.0] + [float(s.medium.index(wavelength_nm)) for s in self.surfaces]
        return np.array(values)

    def reflects(self, i: int) -> bool:
        """Whether surface ``i`` separates two different media (so it can form a ghost)."""
        return self.medium_before(i) != self.surfaces[i].medium

    @property
    def reflecting_surfaces(self) -> tuple[int, ...]:
        return tuple(i for i in range(len(self.surfaces)) if self.reflects(i))

    @property
    def domain_radius(self) -> float:
        """Radius of the disc on z = 0 that holds every ray that can enter the lens.

        With a stop: a ray with |(dx, dy)| <= sin(field) that crosses the front surface
        inside its clear aperture meets z = 0 within the semi-aperture plus the rim's sag
        times tan(field) of the axis (the sag is the largest |z| of the surface inside its
        aperture). The stop and the rims then decide which of those rays pass. Without a
        stop the entrance disc is the aperture, so it is the domain."""
        if self.stop_index is None:
            return self.entrance_radius
        front = self.surfaces[0]
        sag = 0.0 if math.isinf(front.radius) else abs(front.radius) - math.sqrt(
            max(front.radius**2 - front.semi_aperture**2, 0.0))
        return front.semi_aperture + sag * math.tan(math.radians(self.field_angle_deg))

    @property
    def field_sine(self) -> float:
        """sin of the half-diagonal field angle: the bound of |(dx, dy)| in the input domain."""
        return math.sin(math.radians(self.field_angle_deg))
