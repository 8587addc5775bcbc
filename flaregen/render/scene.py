"""Light sources as emitters: point lights by field angle, and HDR source images.

Takes point lights or a source image plus the lens; returns :class:`Emitters`: per emitter a
direction (dx, dy) on the entrance plane, a direction jitter footprint, cos(theta_in), an RGB
power and a group (emitters of a group share the renderer's pupil pre-pass, probed at the
group's :attr:`Emitters.probes`).

- A point light at field angles (theta_x, theta_y) comes from the direction
  normalise(tan theta_x, tan theta_y, 1); its power is ``intensity * colour``.
- A source image is the scene as the sensor would see it (the same frame as the rendered
  image: columns along +x, rows down along -y). Every pixel whose luminance exceeds
  ``threshold`` times the brightest emits its RGB value from the direction whose primary-path
  chief ray (through the centre of the entrance plane) lands on that pixel, found by Newton
  iteration on the exact tracer, jittered over the pixel's footprint.
- :func:`sample_counts` is the seed's quasi-importance sampling: samples per emitter in
  proportion to its luminance, at least one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ImageError, OptionError
from ..lens.model import Lens
from ..trace import trace

__all__ = ["Emitters", "PointLight", "clustered", "emitters_from_image", "emitters_from_lights",
           "light_at_pixel", "sample_counts", "sensor_directions"]

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # linear sRGB -> Y
GROUP_TILE_PX = 32
MAX_INTENSITY = 1e15    # brighter lights overflow the renderer's float accumulation
MAX_EMITTERS = 200_000  # emitting source pixels (each is rendered on its own)


@dataclass(frozen=True)
class PointLight:
    """A light at infinity in the direction given by two field angles (degrees)."""

    theta_x_deg: float
    theta_y_deg: float
    intensity: float = 1.0
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def direction(self) -> np.ndarray:
        v = np.array([math.tan(math.radians(self.theta_x_deg)),
                      math.tan(math.radians(self.theta_y_deg)), 1.0])
        return v / np.linalg.norm(v)


@dataclass(frozen=True)
class Emitters:
    """Emitters for the renderer (arrays of equal length E)."""

    directions: np.ndarray  # (E, 2) dx, dy
    jitter: np.ndarray      # (E, 2) half-widths of the direction footprint
    rgb: np.ndarray         # (E, 3) power
    group: np.ndarray       # (E,) int
    probes: np.ndarray      # (P, 3) dx, dy, group

    @property
    def count(self) -> int:
        return len(self.directions)

    @property
    def cos_in(self) -> np.ndarray:
        return np.sqrt(np.maximum(0.0, 1.0 - (self.directions**2).sum(axis=1)))

    def packed(self) -> np.ndarray:
        """(E, 6) rows dx, dy, jx, jy, cos_in, group for the native renderer."""
        return np.column_stack([self.directions, self.jitter, self.cos_in,
                                self.group.astype(float)])


def _check_in_field(lens: Lens, directions: np.ndarray, what: str) -> None:
    sines = np.hypot(directions[:, 0], directions[:, 1])
    if not np.all(sines <= lens.field_sine * (1 + 1e-9)):  # NaN fails too
        worst = math.degrees(math.asin(min(1.0, float(np.nanmax(sines)))))
        raise OptionError(f"{what} at {worst:.2f} deg lies outside the lens's field "
                          f"({lens.field_angle_deg:.2f} deg, the sensor's half-diagonal)")


def emitters_from_lights(lens: Lens, lights: list[PointLight]) -> Emitters:
    """One emitter (and one pre-pass group) per point light."""
    if not lights:
        raise OptionError("no light given")
    for light in lights:
        angles = (light.theta_x_deg, light.theta_y_deg)
        if not all(math.isfinite(a) and abs(a) < 90.0 for a in angles):
            raise OptionError(f"light field angles must be finite and within (-90, 90) deg, "
                              f"got {angles}")
        if not (0 < light.intensity <= MAX_INTENSITY):
            raise OptionError(f"light intensity must be a positive number up to "
                              f"{MAX_INTENSITY:g}, got {light.intensity!r}")
    dirs = np.array([light.direction()[:2] for light in lights])
    _check_in_field(lens, dirs, "the light")
    rgb = np.array([np.asarray(light.colour, float) * light.intensity for light in lights])
    group = np.arange(len(lights))
    probes = np.column_stack([dirs, group.astype(float)])
    return Emitters(dirs, np.zeros_like(dirs), rgb, group, probes)


def sensor_directions(lens: Lens, points: np.ndarray, iterations: int = 6):
    """Directions (N, 2) whose chief ray (from the centre of z = 0) lands on sensor ``points``
    (N, 2), and the Jacobian d(sensor)/d(direction) there (N, 2, 2). Newton on the tracer."""
    pts = np.asarray(points, dtype=float)
    guess = pts / lens.efl  # tan(theta) of a paraxial lens
    d = guess / np.sqrt(1.0 + (guess**2).sum(axis=1, keepdims=True))
    h = 1e-6
    zeros = np.zeros((len(pts), 2))
    jac = np.zeros((len(pts), 2, 2))
    for _ in range(iterations):
        base = trace(lens, np.hstack([zeros, d]), 550.0, clip=False).rays[:, :2]
        for j in range(2):
            step = d.copy()
            step[:, j] += h
            jac[:, :, j] = (trace(lens, np.hstack([zeros, step]), 550.0,
                                  clip=False).rays[:, :2] - base) / h
        delta = np.linalg.solve(jac, (pts - base)[:, :, None])[:, :, 0]
        d = d + delta
    return d, jac


def light_at_pixel(lens: Lens, x_px: float, y_px: float, width: int | None = None,
                   height: int | None = None, intensity: float = 1.0,
                   colour: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> PointLight:
    """The point light whose image (the chief ray from the centre of the entrance plane, at
    550 nm, where its starburst sits) lands at pixel column ``x_px``, row ``y_px`` of a
    ``width`` x ``height`` render of ``lens`` (default: the sensor's; pixel centres at
    integers, (0, 0) the top-left pixel; values outside the frame place the light off it,
    within the lens's field)."""
    width = width or lens.sensor.width_px
    height = height or round(width * lens.sensor.height_px / lens.sensor.width_px)
    if not all(math.isfinite(v) for v in (x_px, y_px)):
        raise OptionError(f"light position must be finite pixels, got {(x_px, y_px)}")
    pitch = lens.sensor.width_mm / width
    point = np.array([[(x_px + 0.5 - 0.5 * width) * pitch, (0.5 * height - y_px - 0.5) * pitch]])
    d = sensor_directions(lens, point)[0][0]
    _check_in_field(lens, d[None, :], f"a light at pixel ({x_px:g}, {y_px:g})")
    dz = math.sqrt(max(1.0 - d @ d, 0.0))
    return PointLight(math.degrees(math.atan2(d[0], dz)), math.degrees(math.atan2(d[1], dz)),
                      intensity, tuple(colour))


def emitters_from_image(lens: Lens, pixels: np.ndarray, threshold: float = 1e-3,
                        name: str = "source") -> Emitters:
    """Emitters for every source pixel brighter than ``threshold`` x the brightest."""
    img = np.asarray(pixels, dtype=float)
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ImageError(f"{name}: a source must be an RGB image (H, W, 3), got shape "
                         f"{img.shape}")
    if not np.all(np.isfinite(img)):
        raise ImageError(f"{name}: the source has NaN or infinite pixels")
    h, w, _ = img.shape
    aspect, sensor_aspect = w / h, lens.sensor.width_px / lens.sensor.height_px
    if abs(aspect / sensor_aspect - 1.0) > 0.02:
        raise ImageError(f"{name}: source aspect {w}x{h} ({aspect:.3f}) differs from the "
                         f"sensor's {lens.sensor.width_px}x{lens.sensor.height_px} "
                         f"({sensor_aspect:.3f}); give the sensor the plate's aspect "
                         "(flaregen.lens.adjust.with_aspect, as a render does)")
    lum = img @ LUMINANCE
    top = lum.max()
    if not top > 0.0:
        raise ImageError(f"{name}: the source is black (no pixel emits)")
    if not 0.0 <= threshold < 1.0:
        raise OptionError(f"threshold must lie in [0, 1), got {threshold!r}")
    if top > MAX_INTENSITY:
        raise ImageError(f"{name}: the brightest pixel ({top:.3g}) exceeds {MAX_INTENSITY:g}; "
                         "scale the source down (the render is linear)")
    rows, cols = np.nonzero(lum > threshold * top)
    if len(rows) > MAX_EMITTERS:
        raise ImageError(f"{name}: {len(rows)} pixels emit, more than {MAX_EMITTERS}; raise "
                         "--threshold or give a smaller source (each emitting pixel is "
                         "rendered on its own)")
    pitch = lens.sensor.width_mm / w
    points = np.column_stack([(cols + 0.5 - 0.5 * w) * pitch, (0.5 * h - rows - 0.5) * pitch])
    dirs, jac = sensor_directions(lens, points)
    footprint = np.abs(np.linalg.inv(jac)) @ np.array([0.5 * pitch, 0.5 * pitch])
    _check_in_field(lens, dirs, f"{name}: a bright pixel")
    tiles_per_row = (w + GROUP_TILE_PX - 1) // GROUP_TILE_PX
    tile = (rows // GROUP_TILE_PX) * tiles_per_row + cols // GROUP_TILE_PX
    _, group = np.unique(tile, return_inverse=True)
    probes = []
    for g in range(group.max() + 1):
        sel = group == g
        lo = (dirs[sel] - footprint[sel]).min(axis=0)
        hi = (dirs[sel] + footprint[sel]).max(axis=0)
        probes.append([*(0.5 * (lo + hi)), g])
        for cx in (lo[0], hi[0]):
            for cy in (lo[1], hi[1]):
                probes.append([cx, cy, g])
    return Emitters(dirs, footprint, img[rows, cols], group.astype(np.int64), np.array(probes))


def clustered(emitters: Emitters, pixels: int) -> Emitters:
    """The emitters of an image source merged in square blocks of ``pixels`` x ``pixels``
    source pixels (by their footprints): per block one emitter at the power-weighted mean
    direction carrying the block's summed power, in the group of its brightest member, with
    no footprint. A ghost of a direction moves smoothly with it, so the block's ghosts are,
    to first order in the block's extent, its mean direction's ghost (for rasterising ghosts,
    whose cost grows with the emitters). ``pixels`` = 1 keeps every emitter."""
    if pixels <= 1 or emitters.count == 0 or not np.any(emitters.jitter):
        return emitters
    size = 2.0 * pixels * np.maximum(emitters.jitter.max(axis=0), 1e-12)
    cell = np.floor(emitters.directions / size).astype(np.int64)
    _, block = np.unique(cell, axis=0, return_inverse=True)
    block = block.reshape(-1)
    lum = np.maximum(emitters.rgb @ LUMINANCE, 0.0) + 1e-300
    n = int(block.max()) + 1
    weight = np.bincount(block, lum, n)
    dirs = np.column_stack([np.bincount(block, lum * emitters.directions[:, k], n) / weight
                            for k in (0, 1)])
    rgb = np.column_stack([np.bincount(block, emitters.rgb[:, c], n) for c in range(3)])
    brightest = np.zeros(n, dtype=np.int64)
    for e in np.argsort(lum):  # ascending: the brightest member is written last
        brightest[block[e]] = e
    return Emitters(dirs, np.zeros_like(dirs), rgb, emitters.group[brightest],
                    emitters.probes)


def sample_counts(emitters: Emitters, samples: int) -> np.ndarray:
    """Samples per emitter for ``samples`` in all, in proportion to luminance (at least 1)."""
    if samples < 1:
        raise OptionError(f"samples must be >= 1, got {samples}")
    lum = np.maximum(emitters.rgb @ LUMINANCE, 0.0)
    share = lum / lum.sum() if lum.sum() > 0 else np.full(emitters.count, 1.0 / emitters.count)
    return np.maximum(1, np.round(share * samples)).astype(np.int64)
