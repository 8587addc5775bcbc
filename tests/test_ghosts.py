"""Ghost enumeration (the seed's Gamma) and the Fresnel intensity estimate."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import flaregen as fg
from flaregen.errors import GhostError


def test_doublet_two_bounce_ghosts(doublet):
    assert [g.reflections for g in fg.enumerate_ghosts(doublet, 2)] == [(1, 0), (2, 0), (2, 1)]


def _brute_force_count(surfaces, bounces):
    """Count alternating sequences a > b < c > d ... over all tuples (independent of Gamma)."""
    count = 0
    for seq in itertools.product(surfaces, repeat=bounces):
        if all((seq[k] > seq[k + 1]) if k % 2 == 0 else (seq[k] < seq[k + 1])
               for k in range(bounces - 1)):
            count += 1
    return count


def test_double_gauss_counts_follow_gamma(double_gauss):
    reflecting = double_gauss.reflecting_surfaces
    assert 5 not in reflecting and len(reflecting) == 10  # the air-to-air stop reflects nothing
    two = fg.enumerate_ghosts(double_gauss, 2)
    four = fg.enumerate_ghosts(double_gauss, 4)
    assert len(two) == 10 * 9 // 2
    assert len(four) == _brute_force_count(reflecting, 4) == 1695
    assert len(set(four)) == len(four)
    assert all(5 not in g.reflections for g in two + four)


def test_bad_bounces_and_bad_ghosts(doublet, double_gauss):
    with pytest.raises(ValueError, match="even"):
        fg.enumerate_ghosts(doublet, 3)
    with pytest.raises(GhostError, match="alternate"):
        fg.trace(doublet, [[0, 0, 0, 0]], ghost=(0, 2))
    with pytest.raises(GhostError, match="reflects nothing"):
        fg.trace(double_gauss, [[0, 0, 0, 0]], ghost=(5, 2))


def test_intensity_is_fresnel_product(doublet):
    n = doublet.indices(550.0)  # air, N-SSK8, N-SF10, air
    def r(a, b):
        return ((a - b) / (a + b)) ** 2
    r0, r1, r2 = r(n[0], n[1]), r(n[1], n[2]), r(n[2], n[3])
    # (2, 0): in through 0 and 1, reflect at 2, back through 1, reflect at 0, out through 1, 2
    expected = (1 - r0) * (1 - r1) * r2 * (1 - r1) * r0 * (1 - r1) * (1 - r2)
    assert fg.path_transmission(doublet, (2, 0), 550.0) == pytest.approx(expected, rel=1e-12)
    assert fg.path_transmission(doublet, None, 550.0) == pytest.approx(
        (1 - r0) * (1 - r1) * (1 - r2), rel=1e-12)


def test_quarter_wave_coating_cancels_at_design_wavelength():
    from flaregen.lens.coating import Coating
    from flaregen.lens.thinfilm import normal_reflectance as reflectance
    glass = 1.38**2  # the ideal substrate for an MgF2 quarter-wave layer
    assert reflectance(1.0, glass, Coating(1.38, 550.0), 550.0) == pytest.approx(0.0, abs=1e-15)
    bare = reflectance(1.0, 1.52, None, 550.0)
    coated = reflectance(1.0, 1.52, Coating(), 550.0)
    # textbook: R = ((n0 ns - nc^2) / (n0 ns + nc^2))^2 at the design wavelength
    assert coated == pytest.approx(((1.52 - 1.38**2) / (1.52 + 1.38**2)) ** 2, rel=1e-12)
    assert coated < bare


def test_path_transmission_with_shared_factors_is_the_same(double_gauss):
    from flaregen.ghosts import enumerate_ghosts, path_transmission

    wl = np.array([450.0, 550.0, 650.0])
    shared: dict = {}
    for path in [None, *[g.reflections for g in enumerate_ghosts(double_gauss)[:12]]]:
        for reflections in (True, False):
            alone = path_transmission(double_gauss, path, wl, reflections)
            assert np.array_equal(path_transmission(double_gauss, path, wl, reflections,
                                                    factors=shared), alone)
    assert shared  # the refractions were computed once and kept
