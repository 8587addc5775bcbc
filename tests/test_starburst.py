"""Starburst (Fraunhofer pattern of the iris): spike counts, energy, scale, placement, errors.

Physics checks (Goodman, "Introduction to Fourier Optics", ch. 4): a regular N-blade iris
diffracts 2N spikes for odd N and N for even N, perpendicular to its edges; a round aperture
has no spikes and its first dark ring at 1.22 lambda f / D; the pattern scales with lambda.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flaregen.errors import InputError, OptionError
from flaregen.render.spectrum import channel_weights
from flaregen.render.starburst import (
    aperture_mask,
    dust_texture,
    place,
    plan_sampling,
    sensor_to_pixel,
    starburst,
)

# D = 1 mm at f = 50 mm on 5 um pixels: rings every ~5.5 px, the core ~6.7 px at 550 nm
SPIKE_SCENE = dict(aperture_mm=1.0, focal_mm=50.0, pixel_mm=0.005)
WL = np.linspace(400.0, 700.0, 12)


def mono(size, blades, wavelength=550.0, **kwargs):
    """One wavelength, unit weights and power: the normalised pattern itself."""
    args = SPIKE_SCENE | kwargs
    img = starburst(size, blades, args.pop("aperture_mm"), args.pop("focal_mm"),
                    args.pop("pixel_mm"), [wavelength], [[1.0, 1.0, 1.0]], [1.0], 1.0, **args)
    assert np.array_equal(img[..., 0], img[..., 1])
    return img[..., 0]


def polar(img, radii, n_theta=720):
    """Bilinear samples of a square image on circles around its centre pixel, angle counter-
    clockwise from +x (image frame: y up)."""
    c = img.shape[0] // 2
    theta = np.arange(n_theta) * 2.0 * np.pi / n_theta
    x = c + radii[:, None] * np.cos(theta)[None, :]
    y = c - radii[:, None] * np.sin(theta)[None, :]
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    return ((img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx) * (1 - fy)
            + (img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx) * fy)


def angular_profile(img, r_in=20.0, r_out=110.0):
    """Mean over an annulus outside the core of the ring-normalised angular profile."""
    rings = polar(img, np.arange(r_in, r_out, 1.0))
    return (rings / rings.mean(axis=1, keepdims=True)).mean(axis=0)


def harmonics(profile):
    return np.abs(np.fft.rfft(profile)) / len(profile)


@pytest.mark.parametrize("rotation", [0.0, 13.0])
@pytest.mark.parametrize("blades", [5, 6, 7, 8, 9])
def test_spike_count(blades, rotation):
    profile = angular_profile(mono(255, blades, rotation_deg=rotation))
    expected = 2 * blades if blades % 2 else blades
    h = harmonics(profile)
    assert 1 + np.argmax(h[1:200]) == expected
    assert h[expected] > 0.2 * h[0]
    # no harmonic below the symmetry order stands out
    assert np.max(h[1:expected]) < 0.02 * h[0]
    # and counting the maxima of the profile gives the same number
    top = profile.mean() + 0.5 * (profile.max() - profile.mean())
    peaks = (profile > np.roll(profile, 1)) & (profile >= np.roll(profile, -1)) & (profile > top)
    assert peaks.sum() == expected
    # the spikes run along the blade-edge normals rotation + (2k + 1) pi / N, both ways
    normals = rotation + (2 * np.arange(blades) + 1) * 180.0 / blades
    spikes = np.concatenate([normals, normals + 180.0]) % 360.0
    found = np.nonzero(peaks)[0] * 0.5
    gaps = np.abs((found[:, None] - spikes[None, :] + 180.0) % 360.0 - 180.0)
    assert np.all(gaps.min(axis=1) <= 1.0)


def test_round_aperture_has_no_spikes():
    h = harmonics(angular_profile(mono(255, 0)))
    assert np.max(h[1:200]) < 0.02 * h[0]  # measured 0.0085 (the pixel grid)


@pytest.mark.parametrize("blades", [0, 6])
@pytest.mark.parametrize("exclude_core", [True, False])
def test_energy_is_the_requested_fraction(blades, exclude_core):
    weights = channel_weights(WL)
    spectrum = 1.0 + 0.5 * np.sin(WL / 40.0)
    light = spectrum @ weights
    for scene in (SPIKE_SCENE, dict(aperture_mm=25.0, focal_mm=50.0, pixel_mm=0.01875)):
        img = starburst(201, blades, scene["aperture_mm"], scene["focal_mm"], scene["pixel_mm"],
                        WL, weights, spectrum, 0.03, exclude_core=exclude_core,
                        texture=dust_texture(128, seed=3))
        assert img.shape == (201, 201, 3)
        assert np.max(np.abs(img.sum(axis=(0, 1)) / (0.03 * light) - 1.0)) < 1e-6


def test_core_exclusion():
    kept = mono(255, 0, exclude_core=False)
    cut = mono(255, 0)
    c = 127
    assert kept[c, c] == kept.max()
    # the first dark ring is at 1.22 lambda f / D = 6.71 px; nothing is left well inside it
    # (0.85 of it, less the reach of the cubic kernel (2 bins = 2 px) and of a pixel (0.7 px))
    r = np.hypot(*np.mgrid[-c:c + 1, -c:c + 1])
    assert np.all(cut[r < 2.9] == 0.0)
    assert np.sum(kept[r < 6.0]) > 0.8  # the Airy core holds 84 % of the energy
    # beyond the core (1.15 of it plus the same reach) the two differ by the normalisation only
    far = r > 10.5
    ratio = cut[far] / kept[far]
    assert np.ptp(ratio) < 1e-9 * ratio.mean()


def test_first_dark_ring_scales_linearly_with_wavelength():
    scene = dict(aperture_mm=1.0, focal_mm=50.0, pixel_mm=0.002)
    radii = np.arange(0.5, 40.0, 0.05)
    found = []
    for lam in (450.0, 550.0, 650.0):
        profile = polar(mono(255, 0, lam, exclude_core=False, **scene), radii, 360).mean(axis=1)
        first_min = radii[np.argmax(np.diff(profile) > 0)]
        expected = 1.22 * lam * 1e-6 * 50.0 / 1.0 / 0.002  # 1.22 lambda f / D, in pixels
        assert abs(first_min - expected) < 1.0
        found.append(first_min)
    slope = np.polyfit([450.0, 550.0, 650.0], found, 1)
    assert slope[0] == pytest.approx(1.22e-6 * 50.0 / 0.002, rel=0.03)
    assert abs(slope[1]) < 1.0


def _bessel_j1(x):
    """J1 by Bessel's integral (1 / pi) int_0^pi cos(t - x sin t) dt, midpoint rule (exact to
    rounding for a periodic integrand once the points outnumber x)."""
    n = max(256, int(x.max()) + 64)
    t = (np.arange(n) + 0.5) * np.pi / n
    return np.concatenate([np.cos(t[None, :] - v[:, None] * np.sin(t)[None, :]).mean(axis=1)
                           for v in np.array_split(x, 64)])


def _pixel_integrated(size, intensity_of_offset, supersample=8):
    """Sum of a radial or separable intensity over each pixel, by sub-pixel sampling."""
    c = size // 2
    sub = (np.arange(size * supersample) + 0.5) / supersample - 0.5 - c
    values = intensity_of_offset(sub[None, :], sub[:, None])
    values = values.reshape(size, supersample, size, supersample).sum(axis=(1, 3))
    return values / values.sum()


def test_matches_analytic_patterns():
    """Round aperture: Airy (2 J1(u) / u)^2 with u = pi D r p / (f lambda); square of side a:
    sinc^2(a nu_x) sinc^2(a nu_y) (Goodman, sec. 4.4), both integrated over pixels here."""
    size, lam = 255, 550.0
    nu_per_px = SPIKE_SCENE["pixel_mm"] / (SPIKE_SCENE["focal_mm"] * lam * 1e-6)
    d = SPIKE_SCENE["aperture_mm"]
    radii = np.arange(0.0, 0.75 * size, 1.0 / 256.0)
    u = np.pi * d * radii * nu_per_px
    table = np.ones_like(u)
    table[1:] = (2.0 * _bessel_j1(u[1:]) / u[1:]) ** 2
    airy = _pixel_integrated(size, lambda x, y: np.interp(np.hypot(x, y), radii, table))
    side = d / math.sqrt(2.0)  # a square inscribed in the circle of diameter D
    square = _pixel_integrated(size, lambda x, y: (np.sinc(side * nu_per_px * x)
                                                   * np.sinc(side * nu_per_px * y)) ** 2)
    r = np.hypot(*np.mgrid[-127:128, -127:128])
    outside = r > 1.5 * 1.22 * lam * 1e-6 * 50.0 / d / 0.005 + 2.0  # beyond the core
    for ours, ref in ((mono(size, 0, exclude_core=False), airy),
                      (mono(size, 4, exclude_core=False, rotation_deg=-45.0), square)):
        assert np.abs(ours - ref).max() < 0.005 * ref.max()
        assert np.abs(ours - ref).sum() < 0.01  # of a unit total
        assert np.abs(ours - ref)[outside].sum() < 0.03 * ref[outside].sum()


def test_sampling_plan():
    plan = plan_sampling(255, 1.0, 50.0, 0.005, WL)
    assert plan.fft_size == 512
    # the pupil Nyquist spans twice the window at the shortest wavelength: 2 S pixels
    assert plan.fft_size / plan.bins_per_pixel(400.0, 50.0, 0.005) == pytest.approx(2 * 255)
    wide = plan_sampling(512, 25.0, 50.0, 0.01875, WL)
    assert wide.fft_size == 1024 and wide.radius_px == 256.0  # capped: central part only


def test_mask_geometry():
    for blades in (0, 3, 5, 6, 9, 64):
        mask = aperture_mask(256, blades, 17.0, 100.0)
        area = math.pi * 100.0**2 if blades == 0 else \
            0.5 * blades * 100.0**2 * math.sin(2 * math.pi / blades)
        assert mask.sum() == pytest.approx(area, rel=2e-3)
        assert mask.min() == 0.0 and mask.max() == 1.0
    # the renderer's parametrisation: normal at rotation + pi / N, apothem R cos(pi / N)
    mask = aperture_mask(257, 6, 10.0, 100.0)
    phi = math.radians(10.0 + 30.0)
    apothem = 100.0 * math.cos(math.pi / 6)
    for dist, value in ((apothem - 1.0, 1.0), (apothem, 0.5), (apothem + 1.0, 0.0)):
        col = 128 + dist * math.cos(phi)
        row = 128 - dist * math.sin(phi)
        assert mask[round(row), round(col)] == pytest.approx(value, abs=0.45)
    # the vertices sit on the circle, at rotation + 2 k pi / N
    for dist, inside in ((97.0, True), (102.0, False)):
        col = round(128 + dist * math.cos(math.radians(10.0)))
        row = round(128 - dist * math.sin(math.radians(10.0)))
        assert (mask[row, col] > 0.0) == inside


def test_texture_multiplies_the_mask():
    tex = np.ones((64, 64))
    tex[:, :32] = 0.25  # left half (x < 0) dimmed
    mask = aperture_mask(128, 0, 0.0, 60.0, tex)
    clear = aperture_mask(128, 0, 0.0, 60.0)
    assert mask[64, 30] == pytest.approx(0.25 * clear[64, 30])
    assert mask[64, 100] == pytest.approx(clear[64, 100])


def test_dust_texture():
    a = dust_texture(256, seed=5)
    assert a.shape == (256, 256) and a.min() >= 0.0 and a.max() <= 1.0
    assert np.array_equal(a, dust_texture(256, seed=5))
    assert not np.array_equal(a, dust_texture(256, seed=6))
    assert np.median(a) == 1.0  # mostly clear
    assert a.min() < 0.7  # a few dark specks or lines
    assert np.all(dust_texture(64, seed=1, specks=0, scratches=0) == 1.0)


def test_place_subpixel_and_clipping():
    burst = mono(61, 6)[:, :, None] * np.array([1.0, 2.0, 3.0])
    image = np.zeros((120, 160, 3))
    place(image, burst, 70.3, 50.6)
    assert image.sum(axis=(0, 1)) == pytest.approx(burst.sum(axis=(0, 1)), rel=1e-12)
    rows, cols = np.mgrid[0:120, 0:160]
    lum = image[..., 0]
    assert (lum * cols).sum() / lum.sum() == pytest.approx(70.3, abs=1e-9)
    assert (lum * rows).sum() / lum.sum() == pytest.approx(50.6, abs=1e-9)
    # integer position: a plain shifted copy
    exact = place(np.zeros((120, 160, 3)), burst, 40.0, 30.0)
    assert np.array_equal(exact[0:61, 10:71], burst)
    # near and beyond the borders: clipped, never an error
    edge = place(np.zeros((120, 160, 3)), burst, 2.5, 118.2)
    assert 0.0 < edge.sum() < burst.sum()
    gone = place(np.zeros((120, 160, 3)), burst, -100.0, 500.0)
    assert not gone.any()


def test_sensor_to_pixel_matches_the_renderer():
    # pixel centre (col, row) is at x = (col + 0.5 - W / 2) p, y = (H / 2 - row - 0.5) p
    x, y = sensor_to_pixel((10 + 0.5 - 960) * 0.02, (540 - 20 - 0.5) * 0.02, 1920, 1080, 0.02)
    assert (x, y) == pytest.approx((10.0, 20.0))


@pytest.mark.parametrize("blades", [1, 2, -1, 65, 2.5, True])
def test_bad_blades(blades):
    with pytest.raises(OptionError, match="blades"):
        aperture_mask(64, blades)
    with pytest.raises(OptionError, match="blades"):
        starburst(63, blades, 1.0, 50.0, 0.005, [550.0], [[1, 1, 1]], [1.0], 0.1)


@pytest.mark.parametrize("change, error", [
    (dict(aperture_mm=-1.0), OptionError), (dict(focal_mm=float("nan")), OptionError),
    (dict(pixel_mm=0.0), OptionError), (dict(size=2), OptionError),
    (dict(size=5000), OptionError), (dict(fft_size=16), OptionError),
    (dict(fft_size=511), OptionError), (dict(wavelengths_nm=[]), InputError),
    (dict(intensity=-0.1), OptionError), (dict(rotation_deg=float("inf")), OptionError),
    (dict(wavelengths_nm=[float("nan")]), InputError), (dict(weights=[[1.0, 1.0]]), InputError),
    (dict(spectrum=[1.0, 2.0]), InputError), (dict(texture=np.full((8, 8), 1.5)), InputError),
    (dict(texture=np.zeros((8, 8))), InputError), (dict(texture=np.ones(8)), InputError),
])
def test_bad_input(change, error):
    args = dict(size=63, blades=6, aperture_mm=1.0, focal_mm=50.0, pixel_mm=0.005,
                wavelengths_nm=[550.0], weights=[[1.0, 1.0, 1.0]], spectrum=[1.0],
                intensity=0.1) | change
    with pytest.raises(error):
        starburst(**args)


def test_bad_place():
    with pytest.raises(InputError):
        place(np.zeros((10, 10, 3)), np.zeros((5, 5, 4)), 1.0, 1.0)
    with pytest.raises(InputError):
        place(np.zeros((10, 10, 3)), np.zeros((5, 5, 3)), float("nan"), 1.0)
