"""The cutting force law and the materials, against closed forms and quadrature."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core.cutting import (
    feed_per_tooth_m,
    mean_slot_force,
    sine_power_integral,
)
from engraver_ros.core.material import MATERIALS, Material, material

KIENZLE = Material('test', 50.0e6, 0.6, 0.3, 'a test material with a size effect')


def quadrature(mat: Material, depth_m: float, f_z: float, flutes: int,
               alpha: float) -> tuple[float, float, float]:
    """The mean force over a revolution from the instantaneous forces of each flute:
    tangential and edge-normal forces at immersion phi in [0, pi] (a full slot), in the
    feed frame (x along the feed, y across, z the axis), averaged over 2 pi."""
    phi = np.linspace(0.0, math.pi, 100_001)
    h = f_z * np.sin(phi) * math.cos(alpha)
    k_t = mat.k_t_n_m2 * np.power(np.maximum(h, 1e-300) / 1e-3, -mat.m_c)
    f_t = k_t * h * depth_m / math.cos(alpha)
    f_n = mat.normal_ratio * f_t
    f_r, f_a = f_n * math.cos(alpha), f_n * math.sin(alpha)
    fx = -f_t * np.cos(phi) - f_r * np.sin(phi)
    fy = f_t * np.sin(phi) - f_r * np.cos(phi)
    mean = [flutes * np.trapezoid(f, phi) / (2.0 * math.pi) for f in (fx, fy, f_a)]
    return -mean[0], mean[1], mean[2]


def test_a_flat_end_slot_without_size_effect_is_the_textbook_force() -> None:
    """m_c = 0: z d f_z k_r / 4 against the feed, z d f_z k_t / 4 across, none axial."""
    mdf = material('mdf')
    z, d, f_z = 2, 0.3e-3, 0.05e-3
    force = mean_slot_force(mdf, d, f_z, z)
    k_t = mdf.k_t_n_m2
    assert force.across_feed_n == pytest.approx(z * d * f_z * k_t / 4.0, rel=1e-14)
    assert force.against_feed_n == pytest.approx(z * d * f_z * k_t * mdf.normal_ratio / 4.0,
                                                 rel=1e-14)
    assert force.axial_n == 0.0


@pytest.mark.parametrize('alpha_deg', [0.0, 30.0, 45.0])
def test_the_closed_form_equals_the_quadrature_of_the_flutes_forces(alpha_deg: float) -> None:
    alpha = math.radians(alpha_deg)
    force = mean_slot_force(KIENZLE, 0.4e-3, 0.02e-3, 3, alpha)
    against, across, axial = quadrature(KIENZLE, 0.4e-3, 0.02e-3, 3, alpha)
    assert force.against_feed_n == pytest.approx(against, rel=1e-6)
    assert force.across_feed_n == pytest.approx(across, rel=1e-6)
    assert force.axial_n == pytest.approx(axial, rel=1e-6, abs=1e-12)


def test_twice_the_spindle_speed_at_the_same_feed_scales_the_force_by_2_to_m_minus_1() -> None:
    """f_z halves; the force goes as f_z^(1 - m_c): a factor 2^(m_c - 1)."""
    feed, z = 1200.0 / 60e3, 2  # 1200 mm/min [m/s]
    slow = feed_per_tooth_m(feed, 18000.0 * math.pi / 30.0, z)
    fast = feed_per_tooth_m(feed, 36000.0 * math.pi / 30.0, z)
    assert slow == pytest.approx(feed * 60.0 / (18000.0 * z), rel=1e-15)
    assert fast == pytest.approx(slow / 2.0, rel=1e-15)
    for mat in (material('hardwood'), KIENZLE):
        a = mean_slot_force(mat, 0.3e-3, slow, z, math.radians(45.0))
        b = mean_slot_force(mat, 0.3e-3, fast, z, math.radians(45.0))
        for x, y in ((a.against_feed_n, b.against_feed_n), (a.across_feed_n, b.across_feed_n),
                     (a.axial_n, b.axial_n)):
            assert y / x == pytest.approx(2.0 ** (mat.m_c - 1.0), rel=1e-12)


def test_no_force_in_air_and_no_cut_with_the_spindle_stopped() -> None:
    assert mean_slot_force(material('pmma'), 0.0, 1e-5, 2) == mean_slot_force(
        material('pmma'), 1e-3, 0.0, 2)
    assert mean_slot_force(material('pmma'), 0.0, 1e-5, 2).across_feed_n == 0.0
    with pytest.raises(ValueError, match='spindle_rad_s must be > 0 to cut'):
        feed_per_tooth_m(0.02, 0.0, 2)
    with pytest.raises(ValueError, match='depth_m must be finite and >= 0'):
        mean_slot_force(material('pmma'), -1e-3, 1e-5, 2)
    with pytest.raises(ValueError, match=r'edge_angle_rad must be in \[0, pi/2\)'):
        mean_slot_force(material('pmma'), 1e-3, 1e-5, 2, math.pi / 2.0)


def test_sine_power_integrals() -> None:
    assert sine_power_integral(1.0) == pytest.approx(2.0, rel=1e-15)
    assert sine_power_integral(2.0) == pytest.approx(math.pi / 2.0, rel=1e-15)
    assert sine_power_integral(0.0) == pytest.approx(math.pi, rel=1e-15)


def test_the_materials_a_scenario_may_name() -> None:
    for name in ('hardwood', 'mdf', 'pmma', 'paraffin_wax', 'particleboard'):
        mat = material(name)
        assert mat.name == name and mat.k_t_n_m2 > 0.0 and mat.source
    assert MATERIALS['particleboard'].k_t_n_m2 == 32.0e6  # Palubicki (2021)
    with pytest.raises(ValueError, match=r"unknown material 'oak' \(known: particleboard, mdf"):
        material('oak')
    with pytest.raises(ValueError, match=r'm_c must be in \[0, 1\)'):
        Material('x', 1.0, 0.5, 1.0, 'none')
