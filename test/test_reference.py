"""Reference (48): schedule of (t_end, u_d, r_d) segments or a fixed goal."""
import math

import numpy as np
import pytest

from auv_control.reference import Reference, ReferenceConfigError, ScheduledReference
from auv_sim.scenario import AuvEtcError, ReferenceConfig

B, C = 0.561, 0.604


def test_goal_is_constant_and_at_rest():
    ref = ScheduledReference(ReferenceConfig('goal', goal=(0.5, 0.5, 0.2)), 0.01, B, C)
    for k in (0, 1, 5000):
        assert ref.at(k) == Reference(0.5, 0.5, 0.2)


def test_straight_segment_moves_along_heading():
    cfg = ReferenceConfig('trajectory', start=(1.0, 2.0, 0.3), segments=((100.0, 1.0, 0.0),))
    ref = ScheduledReference(cfg, 0.01, B, C)
    r = ref.at(5000)                                  # t = 50 s
    np.testing.assert_allclose([r.x_d, r.y_d, r.psi_d],
                               [1.0 + 50 * math.cos(0.3), 2.0 + 50 * math.sin(0.3), 0.3],
                               rtol=1e-12)
    assert (r.u_d, r.v_d, r.r_d, r.vdot_d) == (1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize('dt', [0.01, 0.02])
def test_circle_segment_heading_and_sway(dt):
    cfg = ReferenceConfig('trajectory', segments=((100.0, 1.0, 0.0), (400.0, 1.0, 0.02)))
    ref = ScheduledReference(cfg, dt, B, C)
    assert ref.at(int(round(100 / dt)) - 1).r_d == 0.0   # boundary on the step grid
    assert ref.at(int(round(100 / dt))).r_d == 0.02
    r = ref.at(int(round(400 / dt)))
    np.testing.assert_allclose(r.psi_d, 0.02 * 300.0, rtol=1e-9)
    # (48): v_d -> -c u_d r_d / b
    np.testing.assert_allclose(r.v_d, -C * 1.0 * 0.02 / B, rtol=1e-6)
    np.testing.assert_allclose(r.vdot_d, -C * r.u_d * r.r_d - B * r.v_d, rtol=1e-12)
    # steady circle: centre p + R(psi_d) (-v_d, u_d) / r_d is the same at every step
    centres = []
    for k in range(int(300 / dt), int(400 / dt), 500):
        q = ref.at(k)
        cp, sp = math.cos(q.psi_d), math.sin(q.psi_d)
        centres.append((q.x_d + (-cp * q.v_d - sp * q.u_d) / q.r_d,
                        q.y_d + (-sp * q.v_d + cp * q.u_d) / q.r_d))
    centres = np.array(centres)
    np.testing.assert_allclose(centres, np.broadcast_to(centres[0], centres.shape), atol=1e-3)


def test_replay_is_deterministic():
    cfg = ReferenceConfig('trajectory', segments=((1.0, 1.0, 0.0), (5.0, 0.5, 0.1)))
    ref = ScheduledReference(cfg, 0.01, B, C)
    later = ref.at(400)
    early = ref.at(50)
    assert ref.at(400) == later
    assert ScheduledReference(cfg, 0.01, B, C).at(50) == early


def test_after_last_segment_speeds_are_kept():
    cfg = ReferenceConfig('trajectory', segments=((1.0, 0.5, 0.1),))
    ref = ScheduledReference(cfg, 0.1, B, C)
    assert ref.speeds(100) == (0.5, 0.1)


@pytest.mark.parametrize('cfg', [ReferenceConfig('goal'), ReferenceConfig('spiral')])
def test_bad_config_raises(cfg):
    with pytest.raises(ReferenceConfigError) as info:
        ScheduledReference(cfg, 0.01, B, C)
    assert isinstance(info.value, AuvEtcError)


def test_at_raw_is_at_as_a_plain_tuple():
    cfg = ReferenceConfig('trajectory', segments=((1.0, 1.0, 0.0), (3.0, 0.5, 0.02)))
    named, flat = ScheduledReference(cfg, 0.01, B, C), ScheduledReference(cfg, 0.01, B, C)
    for k in list(range(300)) + [150, 20]:           # in order, then backwards (a reset)
        r = flat.at_raw(k)
        assert type(r) is tuple and r == tuple(named.at(k))


def test_speeds_in_any_order_are_the_segment_of_each_step():
    from auv_control.reference import ScheduledReference
    from auv_sim.scenario import load_scenario

    ref = ScheduledReference(load_scenario('track').reference, dt=0.01, b=0.561, c=0.604)
    # segments [[100, 1.0, 0.0], [400, 1.0, 0.02]]: step 10000 is the first of the second
    for k, expected in [(20000, (1.0, 0.02)), (5, (1.0, 0.0)), (9999, (1.0, 0.0)),
                        (10000, (1.0, 0.02)), (0, (1.0, 0.0)), (10 ** 9, (1.0, 0.02))]:
        assert ref.speeds(k) == expected, k
