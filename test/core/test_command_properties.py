"""Property: whatever law, gains and state the controller accepts, its command is finite and
within the force limit, or the law refuses with an error (never NaN, never beyond it)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engraver_ros.core import (
    DEFAULT_GAINS,
    LAW_NAMES,
    ControllerConfig,
    Kinematics,
    MachineParams,
    WorkspaceError,
)
from engraver_ros.core.kernel import saturate
from engraver_ros.core.scenario import GAIN_MAX

MACHINE = MachineParams()
KIN = Kinematics(MACHINE)
TILT = MACHINE.tilt_max_rad


def gains(high: float) -> st.SearchStrategy[list[float]]:
    """Three gains over the accepted range [0, high], with both ends and tiny values."""
    return st.lists(st.one_of(st.just(0.0), st.just(high),
                              st.floats(0.0, high, allow_nan=False, allow_infinity=False)),
                    min_size=3, max_size=3)


poses = st.tuples(st.floats(-TILT, TILT), st.floats(-TILT, TILT),
                  st.floats(MACHINE.zp_min_m, MACHINE.zp_max_m))
rates = st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3)          # [m/s]
accelerations = st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3)    # [m/s^2]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(law=st.sampled_from(LAW_NAMES), kp=gains(GAIN_MAX['kp']), kd=gains(GAIN_MAX['kd']),
       mass_scale=st.floats(1e-3, 1e3), limit=st.floats(1e-6, MACHINE.rod_force_max_n),
       pose=poses, rate=rates, ref_pose=poses, ref_rate=rates, ref_acc=accelerations,
       stray=st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3))
def test_commands_are_finite_and_within_the_limit(law, kp, kd, mass_scale, limit, pose,
                                                   rate, ref_pose, ref_rate, ref_acc,
                                                   stray) -> None:
    config = ControllerConfig(law=law, gains={**DEFAULT_GAINS, law: (kp, kd)},
                              mass_scale=mass_scale, force_limit_n=limit)
    control = config.make_law(MACHINE)
    lengths = KIN.rod_lengths(np.array(pose))
    # measured lengths also off the workspace's poses (a state near or past the stroke)
    measured = tuple(float(v + s) for v, s in zip(lengths, stray, strict=True))
    ref = tuple(float(v) for v in KIN.rod_lengths(np.array(ref_pose)))
    try:
        forces = control.command_values(ref, tuple(ref_rate), tuple(ref_acc), measured,
                                        tuple(rate))
    except (WorkspaceError, ValueError):
        return  # refused, with a reason: the controller then sends nothing
    assert all(math.isfinite(f) for f in forces), forces
    assert all(abs(f) <= limit for f in forces), (forces, limit)


@pytest.mark.parametrize('bad', [(math.nan, 0.0, 0.0), (0.0, math.nan, 0.0),
                                 (0.0, 0.0, math.nan)])
def test_saturate_refuses_nan(bad: tuple[float, float, float]) -> None:
    with pytest.raises(ValueError, match='NaN'):
        saturate(bad, 10.0)
    with pytest.raises(ValueError, match='NaN'):
        saturate(bad, None)


def test_saturate_clips_infinities() -> None:
    assert saturate((math.inf, -math.inf, 1.0), 10.0) == (10.0, -10.0, 1.0)
