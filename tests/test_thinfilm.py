"""Thin-film reflectance (Abelès recursion) against an independent characteristic-matrix method.

The reference below is Macleod's characteristic (transfer) matrix method ("Thin-Film Optical
Filters", 4th ed., sec. 2.2-2.4): per layer the 2x2 matrix [[cos d, i sin d / eta],
[i eta sin d, cos d]] with tilted admittances eta_s = n cos(theta), eta_p = n / cos(theta),
angles from Snell's law; [B, C] = prod(M) [1, eta_sub], r = (eta_0 B - C) / (eta_0 B + C),
T = 4 eta_0 Re(eta_sub) / |eta_0 B + C|^2. It shares no code with flaregen.lens.thinfilm.
"""

from __future__ import annotations

import numpy as np
import pytest

from flaregen.errors import InputError
from flaregen.lens import coating
from flaregen.lens.thinfilm import (
    FilmStack,
    normal_reflectance,
    reflectance,
    reflectance_from_substrate,
    response,
    unpolarised,
)

from .reference import macleod

ANGLES = np.radians(np.arange(0.0, 80.01, 0.5))
MGF2 = FilmStack.quarter_wave(1.38, 550.0)
# an asymmetric four-layer stack (outer side first): MgF2 / ZrO2-like / Al2O3-like / TiO2-like
FOUR = FilmStack.from_layers([(1.38, 99.6), (2.05, 134.1), (1.63, 84.4), (2.30, 29.9)])
CASES = {
    "bare": (None, [550.0]),
    "quarter-wave MgF2": (MGF2, [440.0, 480.0, 520.0, 550.0, 590.0, 620.0, 660.0]),
    "four layers": (FOUR, [440.0, 550.0, 660.0]),
}


def _layers(stack):
    return () if stack is None else stack.layers


@pytest.mark.parametrize("name", list(CASES))
def test_against_characteristic_matrix_from_outer_side(name):
    stack, wavelengths = CASES[name]
    for wl in wavelengths:
        res = response(1.0, 1.62, stack, wl, np.cos(ANGLES))
        rs, rp, ts, tp = macleod(1.0, _layers(stack), 1.62, wl, ANGLES)
        assert np.max(np.abs(res.Rs - np.abs(rs) ** 2)) < 1e-9
        assert np.max(np.abs(res.Rp - np.abs(rp) ** 2)) < 1e-9
        avg = unpolarised(*reflectance(1.0, 1.62, stack, wl, np.cos(ANGLES)))
        assert np.max(np.abs(avg - 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2))) < 1e-9
        assert np.max(np.abs(res.Ts - ts)) < 1e-9
        assert np.max(np.abs(res.Tp - tp)) < 1e-9
        # the same sign and phase conventions: the complex amplitudes agree too
        assert np.max(np.abs(res.rs - rs)) < 1e-9
        assert np.max(np.abs(res.rp - rp)) < 1e-9


@pytest.mark.parametrize("name", list(CASES))
def test_against_characteristic_matrix_from_substrate_side(name):
    stack, wavelengths = CASES[name]
    inside = np.radians(np.arange(0.0, 38.0, 0.5))  # below the glass-air critical angle 38.1 deg
    reverse = _layers(stack)[::-1]
    for wl in wavelengths:
        Rs, Rp = reflectance_from_substrate(1.0, 1.62, stack, wl, np.cos(inside))
        rs, rp, _, _ = macleod(1.62, reverse, 1.0, wl, inside)
        assert np.max(np.abs(Rs - np.abs(rs) ** 2)) < 1e-9
        assert np.max(np.abs(Rp - np.abs(rp) ** 2)) < 1e-9


@pytest.mark.parametrize("stack", [None, MGF2, FOUR], ids=["bare", "MgF2", "four"])
def test_energy_conservation_both_sides(stack):
    wl = np.linspace(400.0, 700.0, 13)[:, None]
    res = response(1.0, 1.62, stack, wl, np.cos(ANGLES)[None, :])
    assert np.max(np.abs(res.Rs + res.Ts - 1.0)) < 1e-12
    assert np.max(np.abs(res.Rp + res.Tp - 1.0)) < 1e-12
    rev = None if stack is None else stack.reversed()
    inside = np.cos(np.radians(np.arange(0.0, 90.0, 0.5)))[None, :]
    res = response(1.62, 1.0, rev, wl, inside)
    assert np.max(np.abs(res.Rs + res.Ts - 1.0)) < 1e-12
    assert np.max(np.abs(res.Rp + res.Tp - 1.0)) < 1e-12


def test_normal_incidence_equals_lens_coating():
    wl = np.linspace(380.0, 780.0, 41)
    glass = 1.5 + 0.004 * (550.0 / wl) ** 2  # a dispersive substrate, one index per wavelength
    for coat in (None, coating.Coating(), coating.Coating(1.45, 500.0)):
        stack = FilmStack.from_coating(coat)
        today_out = normal_reflectance(1.0, glass, coat, wl)
        today_in = normal_reflectance(glass, 1.0, coat, wl)
        ours_out = unpolarised(*reflectance(1.0, glass, stack, wl, 1.0))
        ours_in = unpolarised(*reflectance_from_substrate(1.0, glass, stack, wl, 1.0))
        assert np.max(np.abs(ours_out - today_out)) < 1e-12
        assert np.max(np.abs(ours_in - today_in)) < 1e-12
        Rs, Rp = reflectance(1.0, glass, stack, wl, 1.0)
        assert np.max(np.abs(Rs - Rp)) < 1e-15


def test_quarter_wave_thickness_and_minimum():
    assert MGF2.layers == ((1.38, 550.0 / (4 * 1.38)),)
    wl = np.linspace(400.0, 700.0, 3001)
    R = unpolarised(*reflectance(1.0, 1.62, MGF2, wl, 1.0))
    assert wl[np.argmin(R)] == pytest.approx(550.0, abs=0.1)
    assert R.min() == pytest.approx(((1.62 - 1.38**2) / (1.62 + 1.38**2)) ** 2, abs=1e-12)


@pytest.mark.parametrize("n0, n1", [(1.0, 1.5), (1.5, 1.0), (1.0, 1.62)])
def test_brewster_angle_bare(n0, n1):
    theta_b = np.arctan(n1 / n0)
    Rs, Rp = response(n0, n1, None, 550.0, np.cos(theta_b))[2:4]
    assert Rp < 1e-28
    assert Rs > 0.01


def test_total_internal_reflection_from_glass():
    critical = np.arcsin(1.0 / 1.62)
    beyond = np.cos(np.linspace(critical + 1e-9, np.pi / 2, 50))
    for stack in (None, MGF2, FOUR):
        res = response(1.62, 1.0, None if stack is None else stack.reversed(), 550.0, beyond)
        assert np.all(res.Rs == 1.0) and np.all(res.Rp == 1.0)
        assert np.all(res.Ts == 0.0) and np.all(res.Tp == 0.0)
        # the amplitude itself has unit modulus (no clamping needed)
        assert np.max(np.abs(np.abs(res.rs) - 1.0)) < 1e-12
        assert np.max(np.abs(np.abs(res.rp) - 1.0)) < 1e-12
        Rs, Rp = reflectance_from_substrate(1.0, 1.62, stack, 550.0, beyond)
        assert np.all(Rs == 1.0) and np.all(Rp == 1.0)


def test_thick_evanescent_layer_does_not_overflow():
    # a thick low-index film inside glass at a steep angle: the wave decays through it
    stack = FilmStack(((1.0, 5000.0),))
    res = response(1.62, 1.62, stack, 550.0, np.cos(np.radians(60.0)))
    assert np.isfinite(res.Rs) and res.Rs == pytest.approx(1.0, abs=1e-12)


def test_reciprocity_of_power_not_of_phase():
    theta_s = np.radians(np.arange(0.0, 38.0, 1.0))
    cos_s = np.cos(theta_s)
    cos_o = np.sqrt(1.0 - (1.62 * np.sin(theta_s)) ** 2)  # Snell: the same ray outside
    for wl in (450.0, 550.0, 650.0):
        out = response(1.0, 1.62, FOUR, wl, cos_o)
        ins = response(1.62, 1.0, FOUR.reversed(), wl, cos_s)
        assert np.max(np.abs(out.Rs - ins.Rs)) < 1e-12
        assert np.max(np.abs(out.Rp - ins.Rp)) < 1e-12
        # the reflection phase of an asymmetric stack depends on the side
        assert np.max(np.abs(np.angle(out.rs / ins.rs))) > 0.1
        # meeting the layers in the wrong order is a different (wrong) reflectance
        wrong = response(1.62, 1.0, FOUR, wl, cos_s)
        assert np.max(np.abs(wrong.Rs - ins.Rs)) > 1e-3


def test_grazing_and_equal_media():
    for stack in (None, MGF2, FOUR):
        Rs, Rp = reflectance(1.0, 1.62, stack, 550.0, 0.0)
        assert Rs == pytest.approx(1.0, abs=1e-12) and Rp == pytest.approx(1.0, abs=1e-12)
    Rs, Rp = reflectance(1.5, 1.5, None, 550.0, np.array([0.0, 0.5, 1.0]))
    assert np.all(Rs == 0.0) and np.all(Rp == 0.0)


def test_broadcasting_shape():
    wl = np.linspace(400.0, 700.0, 5)[:, None]
    glass = 1.6 + 0.01 * (550.0 / wl) ** 2
    Rs, Rp = reflectance(1.0, glass, MGF2, wl, np.linspace(0.2, 1.0, 7)[None, :])
    assert Rs.shape == Rp.shape == (5, 7)


def test_stack_is_frozen_and_reversible():
    assert FOUR.reversed().reversed() == FOUR
    assert len(FOUR) == 4 and len(FilmStack()) == 0
    with pytest.raises(AttributeError):
        FOUR.layers = ()  # type: ignore[misc]


@pytest.mark.parametrize("layers", [[(1.38, -1.0)], [(0.9, 100.0)], [(float("nan"), 100.0)],
                                    [(1.38, float("inf"))], [(1.38,)], ["abc"]])
def test_bad_layers(layers):
    with pytest.raises(InputError):
        FilmStack.from_layers(layers)


@pytest.mark.parametrize("kwargs", [dict(n_outer=0.8), dict(n_substrate=float("nan")),
                                    dict(wavelength_nm=-550.0), dict(wavelength_nm=np.nan),
                                    dict(cos_theta_outer=1.2), dict(cos_theta_outer=-0.1)])
def test_bad_arguments(kwargs):
    args = dict(n_outer=1.0, n_substrate=1.62, stack=MGF2, wavelength_nm=550.0,
                cos_theta_outer=1.0) | kwargs
    with pytest.raises(InputError, match=next(iter(kwargs))):
        reflectance(**args)
    with pytest.raises(InputError):
        FilmStack.quarter_wave(0.5, 550.0)
    with pytest.raises(InputError):
        FilmStack.quarter_wave(1.38, 0.0)


def test_complex_or_foreign_input_is_refused():
    with pytest.raises(InputError, match="real"):
        reflectance(1.0, 1.5 - 0.1j, None, 550.0, 1.0)
    with pytest.raises(InputError, match="FilmStack"):
        reflectance(1.0, 1.5, [(1.38, 100.0)], 550.0, 1.0)
    with pytest.raises(InputError, match="cos_theta_substrate"):
        reflectance_from_substrate(1.0, 1.5, None, 550.0, 2.0)


def test_frustrated_total_internal_reflection():
    # glass | thin air gap | glass beyond the critical angle: the evanescent wave tunnels
    inside = np.radians(np.arange(40.0, 80.0, 1.0))
    for gap in (50.0, 150.0, 400.0):
        res = response(1.62, 1.62, FilmStack(((1.0, gap),)), 550.0, np.cos(inside))
        rs, rp, ts, tp = macleod(1.62, ((1.0, gap),), 1.62, 550.0, inside)
        assert np.max(np.abs(res.Rs - np.abs(rs) ** 2)) < 1e-9
        assert np.max(np.abs(res.Rp - np.abs(rp) ** 2)) < 1e-9
        assert np.max(np.abs(res.Ts - ts)) < 1e-9
        assert np.max(np.abs(res.Tp - tp)) < 1e-9
        assert np.max(np.abs(res.Rs + res.Ts - 1.0)) < 1e-12
        assert res.Ts.max() > (0.3 if gap < 100.0 else 1e-4)
