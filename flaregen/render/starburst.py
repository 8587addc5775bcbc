"""Starburst: the Fraunhofer diffraction pattern of the iris, to add at a light's primary image.

Takes the iris (blade count, rotation, optional transmission texture), the aperture diameter
and focal length (mm), the sensor pixel pitch (mm) and the rendered wavelengths (nm) with their
RGB weights and the light's spectrum; returns an (S, S, 3) linear-RGB image centred on pixel
(S // 2, S // 2), in the frame of rendered images (columns along sensor +x, rows down along
sensor -y). :func:`place` adds it to an image at a sub-pixel position.

Physics (Goodman, "Introduction to Fourier Optics", 3rd ed., sec. 4.2-4.4 and 5.2; Born & Wolf,
"Principles of Optics", 7th ed., sec. 8.3-8.5). In the Fraunhofer approximation the image of a
point source is |P^(nu)|^2, the squared modulus of the Fourier transform of the pupil
transmission P, where the spatial frequency nu (cycles/mm over the pupil) maps to the
direction angle theta = lambda nu and to the sensor offset f theta = f lambda nu. One FFT of
the mask serves every wavelength: only the frequency-to-pixel scale, p / (f lambda) cycles/mm
per sensor pixel of pitch p, depends on lambda. A round aperture of diameter D has its first
dark ring at 1.22 lambda f / D. Edges diffract perpendicular to themselves; a regular N-blade
iris has 2N spikes for odd N and N for even N (opposite edges are parallel).

Sampling. The mask is sampled on a pupil grid of spacing dp, anti-aliased by a one-pixel
ramp across its edge, and zero-padded to the FFT size M, so the FFT bins are dnu = 1 / (M dp)
apart and the pattern is known up to the pupil Nyquist frequency 1 / (2 dp).
:func:`plan_sampling` picks dp so that this spans twice the output window at the shortest
wavelength (aliased energy then stays far from the window), with the aperture radius in
[min(32, M / 4), M / 4] grid pixels: M >= 4 radius pads by at least 2x, which samples the
intensity (band-limited to the aperture's autocorrelation) at its Nyquist rate. When a wide
aperture would need a finer pupil grid, the pattern covers the central part of the window
only (a field of M f lambda / (2 D) mm), faded out smoothly by a cos^2 taper over the outer
quarter of the Nyquist radius (applied always) and zero beyond. The far field is divided by
the ramp's sinc^2(nu dp) (the edge blur's transfer function along the edge normals). Each
wavelength's pattern is resampled onto sensor pixels by exactly integrating Keys' cubic
interpolant of the FFT bins over each pixel footprint (separable; interpolation when pixels are
smaller than bins, area averaging when larger: no aliasing, no blocks; the interpolant's small
negative lobes are clipped at 0).

Energy. With ``exclude_core`` (default) the central peak, the disc inside the first dark ring
1.22 lambda f / D_eq of the equal-area round aperture, is removed (smoothly, over 0.85-1.15 of
that radius) before resampling: the renderer already draws the light's own image there. Each
wavelength's remaining pattern is normalised to unit sum over the window, so the returned
image sums, per channel, to exactly ``intensity * (spectrum @ weights)``: the requested
fraction of the light's power (RGB).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, OptionError
from .plan_schema import check_blades

__all__ = ["Sampling", "aperture_mask", "dust_texture", "place", "plan_sampling",
           "sensor_to_pixel", "starburst"]

MAX_SIZE = 1024
FFT_SIZES = (64, 2048)
CORE_EDGES = (0.85, 1.15)  # the excluded core fades out over these fractions of its radius
TAPER_START = 0.75  # the Nyquist taper starts at this fraction of the pupil Nyquist radius


@dataclass(frozen=True)
class Sampling:
    """The pupil grid of a starburst: FFT size, aperture radius (grid px), spacing (mm)."""

    fft_size: int
    radius_px: float
    pupil_mm: float

    def bins_per_pixel(self, wavelength_nm, focal_mm: float, pixel_mm: float):
        """FFT bins per sensor pixel at the wavelengths: p M dp / (f lambda)."""
        lam_mm = np.asarray(wavelength_nm, dtype=float) * 1e-6
        return pixel_mm * self.fft_size * self.pupil_mm / (focal_mm * lam_mm)


# --- validation -------------------------------------------------------------------------------

def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise OptionError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _size(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not (
            low <= value <= high):
        raise OptionError(f"{name} must be an integer in {low}..{high}, got {value!r}")
    return int(value)


def _rotation(rotation_deg) -> float:
    try:
        r = float(rotation_deg)
    except (TypeError, ValueError):
        raise OptionError(f"iris rotation must be a number (degrees), got {rotation_deg!r}") \
            from None
    if not math.isfinite(r):
        raise OptionError(f"iris rotation must be finite, got {rotation_deg!r}")
    return r


def _texture(texture) -> np.ndarray:
    tex = np.asarray(texture, dtype=float)
    if tex.ndim != 2 or min(tex.shape) < 2:
        raise InputError(f"aperture texture must be a 2-D array of at least 2x2, got shape "
                         f"{tex.shape}")
    if not np.all(np.isfinite(tex)) or tex.min() < 0.0 or tex.max() > 1.0:
        raise InputError("aperture texture values must be finite and in [0, 1]")
    return tex


# --- the aperture -----------------------------------------------------------------------------

def _signed_distance(x, y, blades: int, rotation_deg: float, radius: float):
    """Distance outside the iris boundary (negative inside), in the units of x, y."""
    if blades == 0:
        return np.hypot(x, y) - radius
    rot = math.radians(rotation_deg)
    apothem = radius * math.cos(math.pi / blades)
    dist = np.full(np.broadcast(x, y).shape, -np.inf)
    for k in range(blades):
        phi = rot + (2 * k + 1) * math.pi / blades
        dist = np.maximum(dist, x * math.cos(phi) + y * math.sin(phi))
    return dist - apothem


def _bilinear(image: np.ndarray, rows, cols) -> np.ndarray:
    """Bilinear samples of ``image`` at fractional (row, col), clamped to the edges."""
    h, w = image.shape
    r = np.clip(rows, 0.0, h - 1.0)
    c = np.clip(cols, 0.0, w - 1.0)
    r0 = np.minimum(r.astype(int), h - 2)
    c0 = np.minimum(c.astype(int), w - 2)
    fr, fc = r - r0, c - c0
    top = image[r0, c0] * (1 - fc) + image[r0, c0 + 1] * fc
    bottom = image[r0 + 1, c0] * (1 - fc) + image[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


def aperture_mask(size: int, blades: int = 0, rotation_deg: float = 0.0,
                  radius_px: float | None = None, texture=None) -> np.ndarray:
    """Anti-aliased transmission of the iris on a ``size`` x ``size`` grid, values in [0, 1].

    The iris is centred on the grid ((size - 1) / 2 in both axes), in the image frame: x along
    columns, y up (against rows). ``blades`` = 0 is a disc of radius ``radius_px`` (default
    size / 2 - 1); 3..64 blades is the renderer's regular polygon: edge normals at angles
    rotation + (2k + 1) pi / N, apothem cos(pi / N) times the radius (vertices on the circle at
    rotation + 2 k pi / N). Coverage is clip(0.5 - d, 0, 1) for the signed distance d (px) to
    the boundary. ``texture`` (2-D, values in [0, 1], any shape, row 0 at the top) covers the
    square circumscribing the circle of radius ``radius_px`` and multiplies the mask
    (box-filtered when it has several texels per mask pixel, then bilinearly resampled).
    """
    size = _size("mask size", size, 4, 4096)
    blades = check_blades(blades)
    rotation_deg = _rotation(rotation_deg)
    radius = size / 2.0 - 1.0 if radius_px is None else _positive("radius_px", radius_px)
    if radius > size / 2.0:
        raise OptionError(f"radius_px {radius} does not fit a {size}-pixel grid")
    centre = (size - 1) / 2.0
    coords = np.arange(size, dtype=float) - centre
    x = coords[None, :]
    y = -coords[:, None]
    mask = np.clip(0.5 - _signed_distance(x, y, blades, rotation_deg, radius), 0.0, 1.0)
    if texture is not None:
        tex = _texture(texture)
        # texels per mask pixel: box-filter first (keeping at least 2 x 2 texels)
        pool = int(min(min(tex.shape) // (2.0 * radius), min(tex.shape) // 2))
        if pool >= 2:
            h, w = (tex.shape[0] // pool) * pool, (tex.shape[1] // pool) * pool
            tex = tex[:h, :w].reshape(h // pool, pool, w // pool, pool).mean(axis=(1, 3))
        h, w = tex.shape
        cols = (x + radius) * (w / (2.0 * radius)) - 0.5
        rows = (radius - y) * (h / (2.0 * radius)) - 0.5
        mask = mask * _bilinear(tex, np.broadcast_to(rows, mask.shape),
                                np.broadcast_to(cols, mask.shape))
    return mask


def dust_texture(size: int = 256, seed: int = 0, specks: int = 12,
                 scratches: int = 3) -> np.ndarray:
    """A procedural dust-and-scratch transmission texture, (size, size) values in [0, 1].

    Seeded (``numpy.random.default_rng(seed)``): ``specks`` soft dark discs (radius 0.4-2 % of
    the size, 30-90 % opaque) and ``scratches`` thin anti-aliased lines (0.5-1.5 px wide,
    20-60 % opaque, 20-60 % of the size long), multiplied into a clear (1) background.
    """
    size = _size("texture size", size, 8, 4096)
    specks = _size("specks", specks, 0, 10000)
    scratches = _size("scratches", scratches, 0, 10000)
    rng = np.random.default_rng(seed)
    idx = np.arange(size, dtype=float) + 0.5
    x = idx[None, :]
    y = idx[:, None]
    tex = np.ones((size, size))
    for _ in range(specks):
        cx, cy = rng.uniform(0.0, size, 2)
        r = rng.uniform(0.004, 0.02) * size
        dark = rng.uniform(0.3, 0.9)
        cover = np.clip(0.5 - (np.hypot(x - cx, y - cy) - r), 0.0, 1.0)
        tex *= 1.0 - dark * cover
    for _ in range(scratches):
        cx, cy = rng.uniform(0.1 * size, 0.9 * size, 2)
        half = 0.5 * rng.uniform(0.2, 0.6) * size
        ang = rng.uniform(0.0, math.pi)
        ux, uy = math.cos(ang), math.sin(ang)
        width = rng.uniform(0.5, 1.5)
        dark = rng.uniform(0.2, 0.6)
        along = (x - cx) * ux + (y - cy) * uy
        across = np.abs(-(x - cx) * uy + (y - cy) * ux)
        dist = np.maximum(across - 0.5 * width, np.abs(along) - half)
        cover = np.clip(0.5 - dist, 0.0, 1.0) * min(1.0, width)
        tex *= 1.0 - dark * cover
    return tex


# --- sampling and resampling ------------------------------------------------------------------

def plan_sampling(size: int, aperture_mm: float, focal_mm: float, pixel_mm: float,
                  wavelengths_nm, fft_size: int | None = None) -> Sampling:
    """The pupil grid for an S-pixel window: see the module docstring.

    ``fft_size`` (even, 64..2048) defaults to the smallest power of two >= max(2 S,
    4 radius), at most 1024 (and at least 64).
    """
    size = _size("starburst size", size, 3, MAX_SIZE)
    d = _positive("aperture_mm", aperture_mm)
    f = _positive("focal_mm", focal_mm)
    p = _positive("pixel_mm", pixel_mm)
    lam = np.atleast_1d(np.asarray(wavelengths_nm, dtype=float))
    if lam.size == 0 or not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
        raise InputError("wavelengths_nm must be finite values > 0 nm")
    lam_min = float(lam.min()) * 1e-6
    fit = d * size * p / (f * lam_min)  # radius (px) whose Nyquist spans twice the window
    if fft_size is None:
        need = max(2 * size, 4 * math.ceil(max(fit, 32.0)))
        fft_size = int(min(1024, max(64, 1 << (need - 1).bit_length())))
    m = _size("fft_size", fft_size, *FFT_SIZES)
    if m % 2:
        raise OptionError(f"fft_size must be even, got {m}")
    radius = float(np.clip(fit, min(32.0, m / 4.0), m / 4.0))
    return Sampling(m, radius, d / (2.0 * radius))


def _cubic_integral(t: np.ndarray) -> np.ndarray:
    """Integral from -inf to t of Keys' cubic convolution kernel (a = -1/2, support |u| < 2).

    Keys, "Cubic convolution interpolation for digital image processing", IEEE Trans. ASSP
    29(6), 1981: K(u) = 1.5|u|^3 - 2.5|u|^2 + 1 on |u| <= 1, -0.5|u|^3 + 2.5|u|^2 - 4|u| + 2
    on 1 < |u| < 2. It interpolates samples with third-order accuracy and sums to 1.
    """
    s = np.minimum(np.abs(t), 2.0)
    inner = np.minimum(s, 1.0)
    part = 0.375 * inner**4 - (2.5 / 3.0) * inner**3 + inner

    def outer(u):
        return -0.125 * u**4 + (2.5 / 3.0) * u**3 - 2.0 * u**2 + 2.0 * u

    part = part + np.where(s > 1.0, outer(s) - outer(1.0), 0.0)
    return 0.5 + np.sign(t) * part


def _resampling_band(size: int, m: int, beta: float):
    """Banded resampling weights from FFT bins to sensor pixels along one axis.

    Pixel j covers bin coordinates m/2 + (j - size // 2 -+ 0.5) beta (bin m/2 is frequency 0);
    its weight on bin k is the integral of that bin's cubic kernel over the footprint, so that
    W I W^T integrates the interpolated pattern over every pixel. Returns the pixels ``rows``
    that touch a bin, their weights (len(rows), width) and the bins (same shape) that they
    weigh; bins past the last one are clamped to it with zero weight.
    """
    offsets = np.arange(size, dtype=float) - size // 2
    lo = m / 2 + (offsets - 0.5) * beta
    hi = m / 2 + (offsets + 0.5) * beta
    rows = np.nonzero((hi > -2.0) & (lo < m + 1.0))[0]
    start = np.maximum(np.floor(lo[rows]).astype(int) - 1, 0)
    width = math.ceil(beta) + 4
    k = start[:, None] + np.arange(width)[None, :]
    weights = _cubic_integral(hi[rows, None] - k) - _cubic_integral(lo[rows, None] - k)
    weights[k > m - 1] = 0.0
    return rows, weights, np.minimum(k, m - 1)


def _resample(power: np.ndarray, weights: np.ndarray, k: np.ndarray) -> np.ndarray:
    """W power W^T for the banded W of :func:`_resampling_band` (both axes alike)."""
    lo, hi = int(k.min()), int(k.max()) + 1
    sub = power[lo:hi, lo:hi]
    k = k - lo
    n = len(k)
    half = np.zeros((n, hi - lo))
    for o in range(weights.shape[1]):
        half += weights[:, o, None] * sub[k[:, o], :]
    out = np.zeros((n, n))
    for o in range(weights.shape[1]):
        out += half[:, k[:, o]] * weights[None, :, o]
    return out


@functools.lru_cache(maxsize=8)
def _spectral_weights(m: int) -> np.ndarray:
    """Per fft-shifted bin: the Nyquist taper over the sampling filter of the mask.

    The taper is a cos^2 fade from TAPER_START to 1 of the Nyquist radius m / 2 bins. The
    anti-aliased mask is the aperture blurred by a one-pixel ramp across its edge, which
    scales the far field by sinc^2(nu dp) along the edge normals (the directions of the
    spikes, and of every direction for a disc); dividing by it restores the edge diffraction.
    """
    k = np.arange(m, dtype=float) - m / 2
    rho = np.hypot(k[None, :], k[:, None]) / m  # nu dp
    u = np.clip((2.0 * rho - TAPER_START) / (1.0 - TAPER_START), 0.0, 1.0)
    weights = np.cos(0.5 * math.pi * u) ** 2 / np.sinc(np.minimum(rho, 0.5)) ** 2
    weights.flags.writeable = False
    return weights


def _exclude_core(power: np.ndarray, core_bins: float) -> None:
    """Multiply the central bins by a smoothstep that removes the disc of ``core_bins``."""
    m = power.shape[0]
    reach = min(m // 2, math.ceil(CORE_EDGES[1] * core_bins) + 1)
    sl = slice(m // 2 - reach, m // 2 + reach + 1)
    k = np.arange(-reach, reach + 1, dtype=float)
    rho = np.hypot(k[None, :], k[:, None])
    lo, hi = CORE_EDGES
    s = np.clip((rho / core_bins - lo) / (hi - lo), 0.0, 1.0)
    power[sl, sl] *= s * s * (3.0 - 2.0 * s)


def _equal_area_radius(blades: int, radius: float) -> float:
    if blades == 0:
        return radius
    return radius * math.sqrt(blades * math.sin(2.0 * math.pi / blades) / (2.0 * math.pi))


# --- the starburst ----------------------------------------------------------------------------

def starburst(size: int, blades: int, aperture_mm: float, focal_mm: float, pixel_mm: float,
              wavelengths_nm, weights, spectrum, intensity: float, *,
              rotation_deg: float = 0.0, texture=None, exclude_core: bool = True,
              fft_size: int | None = None) -> np.ndarray:
    """The iris's diffraction pattern as an (S, S, 3) float64 linear-RGB image.

    Args:
        size: S, 3..1024 pixels; the light's position is pixel (S // 2, S // 2).
        blades, rotation_deg, texture: the iris, as in :func:`aperture_mask`.
        aperture_mm: the iris (pupil) diameter D, mm, across the circumscribed circle.
        focal_mm: the focal length f, mm (sensor offset = f * angle).
        pixel_mm: the sensor pixel pitch, mm.
        wavelengths_nm: (L,) rendered wavelengths; ``weights``: their (L, 3) RGB weights, e.g.
            :func:`flaregen.render.spectrum.channel_weights`; ``spectrum``: (L,) the light's
            spectral power at them (its RGB power is ``spectrum @ weights``).
        intensity: the fraction (>= 0) of the light's power that the starburst carries.
        exclude_core: drop the central peak (True) or keep it (False); either way the image
            sums per channel to ``intensity * spectrum @ weights``.
        fft_size: the FFT size M (64..2048; default: see :func:`plan_sampling`).
    """
    size = _size("starburst size", size, 3, MAX_SIZE)
    blades = check_blades(blades)
    lam = np.atleast_1d(np.asarray(wavelengths_nm, dtype=float))
    if lam.ndim != 1 or lam.size == 0 or not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
        raise InputError("wavelengths_nm must be a 1-D array of finite values > 0 nm")
    w = np.asarray(weights, dtype=float)
    s = np.atleast_1d(np.asarray(spectrum, dtype=float))
    if w.shape != (len(lam), 3) or not np.all(np.isfinite(w)):
        raise InputError(f"weights must be a finite ({len(lam)}, 3) array, got shape {w.shape}")
    if s.shape != lam.shape or not np.all(np.isfinite(s)):
        raise InputError(f"spectrum must be a finite ({len(lam)},) array, got shape {s.shape}")
    gain = float(intensity)
    if not (math.isfinite(gain) and gain >= 0.0):
        raise OptionError(f"intensity must be finite and >= 0, got {intensity!r}")
    plan = plan_sampling(size, aperture_mm, focal_mm, pixel_mm, lam, fft_size)
    m = plan.fft_size

    grid = min(m, 2 * math.ceil(plan.radius_px) + 4)
    mask = aperture_mask(grid, blades, rotation_deg, plan.radius_px, texture)
    if not mask.sum() > 0.0:
        raise InputError("the aperture is opaque (the texture blocks all light)")
    field = np.fft.fft2(mask, s=(m, m))  # the far-field amplitude
    power = np.fft.fftshift(field.real ** 2 + field.imag ** 2)
    power *= _spectral_weights(m)
    if exclude_core:
        _exclude_core(power, 0.61 * m / _equal_area_radius(blades, plan.radius_px))

    planes = np.zeros((3, size, size))
    for lam_nm, colour in zip(lam, s[:, None] * w, strict=True):
        beta = float(plan.bins_per_pixel(lam_nm, focal_mm, pixel_mm))
        rows, band, bins = _resampling_band(size, m, beta)
        block = np.maximum(_resample(power, band, bins), 0.0)  # cubic lobes dip below 0
        total = block.sum()
        if not total > 0.0:
            raise OptionError(
                f"at {lam_nm:g} nm the {size}-pixel window lies inside the central peak; "
                "enlarge the window or pass exclude_core=False")
        sl = slice(rows[0], rows[-1] + 1)
        block *= 1.0 / total
        for c in range(3):
            planes[c, sl, sl] += (gain * colour[c]) * block
    return np.ascontiguousarray(planes.transpose(1, 2, 0))


def sensor_to_pixel(x_mm: float, y_mm: float, width: int, height: int, pixel_mm: float):
    """The renderer's pixel coordinates (x_px along columns, y_px along rows; pixel centres
    at integers) of the sensor point (x_mm, y_mm)."""
    return x_mm / pixel_mm + 0.5 * width - 0.5, -y_mm / pixel_mm + 0.5 * height - 0.5


def place(image: np.ndarray, burst: np.ndarray, x_px: float, y_px: float) -> np.ndarray:
    """Add ``burst`` (S, S, C) to ``image`` (H, W, C) in place, its pixel (S // 2, S // 2) at
    the sub-pixel position (x_px along columns, y_px along rows; pixel centres at integers).

    The sub-pixel shift splits the burst bilinearly over four integer offsets, like the
    renderer's splats, so the added energy is exact unless parts fall outside the image,
    which are clipped. Returns ``image``.
    """
    if image.ndim != 3 or burst.ndim != 3 or image.shape[2] != burst.shape[2]:
        raise InputError(f"place() needs (H, W, C) and (S, S, C) arrays, got {image.shape} and "
                         f"{burst.shape}")
    if not (math.isfinite(x_px) and math.isfinite(y_px)):
        raise InputError(f"starburst position must be finite, got ({x_px!r}, {y_px!r})")
    h, w = image.shape[:2]
    sh, sw = burst.shape[:2]
    fx, fy = math.floor(x_px), math.floor(y_px)
    ax, ay = x_px - fx, y_px - fy
    for dy, wy in ((0, 1.0 - ay), (1, ay)):
        for dx, wx in ((0, 1.0 - ax), (1, ax)):
            if wx * wy == 0.0:
                continue
            top = fy + dy - sh // 2
            left = fx + dx - sw // 2
            r0, r1 = max(0, top), min(h, top + sh)
            c0, c1 = max(0, left), min(w, left + sw)
            if r0 >= r1 or c0 >= c1:
                continue
            image[r0:r1, c0:c1] += (wx * wy) * burst[r0 - top:r1 - top, c0 - left:c1 - left]
    return image
