"""One plant step of the cut: the force of a straight groove against the law's closed form,
its direction, the spindle's effect, and the alarms (no graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engraver_ros.core.cutter import CutAlarm, Cutter, Spindle
from engraver_ros.core.cutting import feed_per_tooth_m, mean_slot_force
from engraver_ros.core.material import material
from engraver_ros.core.tool import BallEnd, FlatEnd, VBit
from engraver_ros.core.workpiece import Stock, ZMap

MM = 1e-3
RPM = math.pi / 30.0  # [rad/s per rpm]
STOCK = Stock(min_xy_m=(0.0, 0.0), size_m=(20 * MM, 20 * MM, 5 * MM), top_z_m=0.0)
V90 = VBit(flutes=2, flute_length_m=3 * MM, angle_rad=math.radians(90.0), tip_flat_m=0.1 * MM)
TOOLS = {1: V90, 2: FlatEnd(flutes=2, flute_length_m=1 * MM, diameter_m=0.8 * MM),
         3: BallEnd(flutes=2, flute_length_m=3 * MM, ball_radius_m=0.5 * MM)}
DT = 1e-3  # [s] one plant step at 1 kHz
M3 = Spindle(1, 18000 * RPM, 'cw')


def groove(spindle: Spindle, direction: tuple[float, float] = (1.0, 0.0), depth: float = 0.3 * MM,
           feed: float = 0.02, steps: int = 300) -> list[tuple[float, float, float]]:
    """The force of each step of a straight groove from the stock's centre region at
    ``feed`` [m/s] along ``direction``, ``depth`` deep."""
    cutter = Cutter(ZMap(STOCK, 0.02 * MM), material('mdf'), TOOLS)
    ux, uy = direction
    start = np.array([10 * MM - 3 * MM * ux, 10 * MM - 3 * MM * uy, -depth])
    step = feed * DT * np.array([ux, uy, 0.0])
    return [cutter.step(tuple(start + k * step), tuple(start + (k + 1) * step), DT, spindle)
            for k in range(steps)]


def test_a_straight_v_groove_pushes_back_with_the_law_s_force() -> None:
    """Past the entry, every step's force is the law's for the groove's depth and the
    feed per tooth (20 mm/s, 18,000 rpm, 2 flutes): against the motion, to its left (M3),
    and up the axis."""
    forces = np.array(groove(M3))[50:]
    f_z = feed_per_tooth_m(0.02, 18000 * RPM, 2)
    law = mean_slot_force(material('mdf'), 0.3 * MM, f_z, 2, math.radians(45.0))
    np.testing.assert_allclose(forces[:, 0], -law.against_feed_n, rtol=2e-3)
    np.testing.assert_allclose(forces[:, 1], law.across_feed_n, rtol=2e-3)
    np.testing.assert_allclose(forces[:, 2], law.axial_n, rtol=2e-3)
    assert law.against_feed_n > 0 and law.across_feed_n > 0 and law.axial_n > 0


def test_the_force_turns_with_the_motion_and_the_spindle_s_direction() -> None:
    along_x = np.array(groove(M3))[50:].mean(axis=0)
    diagonal = np.array(groove(M3, (math.sqrt(0.5), math.sqrt(0.5))))[50:].mean(axis=0)
    c, s = math.sqrt(0.5), math.sqrt(0.5)  # along_x rotated by 45 degrees
    np.testing.assert_allclose(diagonal, [c * along_x[0] - s * along_x[1],
                                          s * along_x[0] + c * along_x[1], along_x[2]],
                               rtol=5e-3)
    m4 = np.array(groove(Spindle(1, 18000 * RPM, 'ccw')))[50:].mean(axis=0)
    np.testing.assert_allclose(m4, [along_x[0], -along_x[1], along_x[2]], rtol=1e-12)


def test_twice_the_spindle_speed_halves_the_force_without_a_size_effect() -> None:
    slow = np.array(groove(M3))[50:]
    fast = np.array(groove(Spindle(1, 36000 * RPM, 'cw')))[50:]
    np.testing.assert_allclose(fast, slow / 2.0, rtol=1e-12)


def test_a_ball_end_s_force_sums_its_leaning_edge() -> None:
    """m_c = 0: against the feed k_r z f_z / (2 pi) I_2 times the integral of cos(alpha)
    over the engaged height, which for a sphere is the groove's section over 2R; axially
    the integral of sin(alpha), (R d - d^2 / 2) / R."""
    r, d = 0.5 * MM, 0.3 * MM
    mdf = material('mdf')
    cutter = Cutter(ZMap(STOCK, 0.02 * MM), mdf, TOOLS)
    f_z = 1e-5
    against, across, axial = cutter.slot_force(TOOLS[3], d, f_z)
    scale = 2 * mdf.k_t_n_m2 * f_z / (2 * math.pi)  # z A / (2 pi) per unit height
    assert across == pytest.approx(scale * (math.pi / 2) * d, rel=1e-12)
    assert against == pytest.approx(scale * mdf.normal_ratio * (math.pi / 2)
                                    * TOOLS[3].groove_area_m2(d) / (2 * r), rel=1e-10)
    assert axial == pytest.approx(scale * mdf.normal_ratio * 2 * (r * d - d * d / 2) / r,
                                  rel=1e-10)


def test_in_air_nothing_is_cut_and_nothing_pushes() -> None:
    cutter = Cutter(ZMap(STOCK, 0.02 * MM), material('mdf'), TOOLS)
    assert cutter.step((5 * MM, 5 * MM, 1 * MM), (6 * MM, 5 * MM, 1 * MM), DT, M3) == (0, 0, 0)
    assert cutter.zmap.tiles == {}
    # no tool and the spindle stopped are no fault in air
    assert cutter.step((5 * MM, 5 * MM, 1 * MM), (6 * MM, 5 * MM, 1 * MM), DT,
                       Spindle(0, 0.0, 'off')) == (0, 0, 0)


@pytest.mark.parametrize(('spindle', 'end_z', 'match'), [
    (Spindle(1, 18000 * RPM, 'off'), -0.3 * MM, r'cutting with the spindle stopped'),
    (Spindle(1, 0.0, 'cw'), -0.3 * MM, r'cutting with the spindle stopped'),
    (Spindle(0, 18000 * RPM, 'cw'), -0.3 * MM, 'the tip reaches the material with no tool'),
    (Spindle(7, 18000 * RPM, 'cw'), -0.3 * MM, 'tool 7 is not in the tool table'),
    (Spindle(2, 18000 * RPM, 'cw'), -1.5 * MM, r'the shank is in the material: material '
     r'0\.0015 m above the tip, the flutes are 0\.001 m long'),
])
def test_a_cut_the_machine_must_not_make_is_an_alarm(spindle: Spindle, end_z: float,
                                                     match: str) -> None:
    cutter = Cutter(ZMap(STOCK, 0.02 * MM), material('mdf'), TOOLS)
    with pytest.raises(CutAlarm, match=match):
        cutter.step((5 * MM, 5 * MM, end_z), (5.02 * MM, 5 * MM, end_z), DT, spindle)
