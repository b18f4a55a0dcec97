"""Formation guidance: slot (112), LOS (115)-(116), virtual structure (122); broadcaster."""
import math

import numpy as np
import pytest

from auv_formation.broadcaster import LeaderBroadcaster
from auv_formation.guidance import FollowerGuidance, GuidanceError, los_heading, slot_position
from auv_sim.scenario import AuvEtcError, LosConfig, load_scenario


@pytest.fixture(scope='module')
def formation():
    return load_scenario('formation_etc')


@pytest.mark.parametrize('psi_l', np.linspace(-math.pi, math.pi, 9))
@pytest.mark.parametrize('offset', [(-5.0, -5.0), (-5.0, 5.0), (3.0, 0.0)])
def test_slot_is_at_offset_in_leader_frame(psi_l, offset):
    leader = (2.0, -1.0, psi_l)
    xs, ys = slot_position(leader, offset)
    c, s = math.cos(psi_l), math.sin(psi_l)
    body = (c * (xs - 2.0) + s * (ys + 1.0), -s * (xs - 2.0) + c * (ys + 1.0))
    np.testing.assert_allclose(body, offset, atol=1e-12)
    # and a follower sitting in its slot has zero LOS error and the leader's heading
    psi_fd, e_x, e_y = los_heading(leader, (xs, ys), offset, 3.0, 1.0)
    np.testing.assert_allclose([e_x, e_y, psi_fd], [0.0, 0.0, psi_l], atol=1e-12)


@pytest.mark.parametrize('psi_l', [0.0, 0.7, 2.5, -2.0])
@pytest.mark.parametrize('side', [1.0, -1.0])
def test_los_steers_towards_slot(psi_l, side):
    leader = (0.0, 0.0, psi_l)
    offset = (-5.0, 0.0)
    xs, ys = slot_position(leader, offset)
    # follower displaced sideways (leader frame y) by `side` metres
    xf, yf = xs - math.sin(psi_l) * 2.0 * side, ys + math.cos(psi_l) * 2.0 * side
    psi_fd, e_x, e_y = los_heading(leader, (xf, yf), offset, 3.0, 1.0)
    np.testing.assert_allclose(e_y, 2.0 * side, atol=1e-12)
    # moving along psi_fd reduces the lateral distance to the slot line
    step = (math.cos(psi_fd), math.sin(psi_fd))
    lateral_rate = -math.sin(psi_l) * step[0] + math.cos(psi_l) * step[1]
    assert lateral_rate * side < 0.0
    delta = 3.0 + 1.0 * np.sign(e_x - e_y)
    np.testing.assert_allclose(psi_fd, psi_l - math.atan(e_y / delta), rtol=1e-12)


def test_virtual_structure_speeds(formation):
    g = FollowerGuidance(formation, 'follower_1')
    u_l, v_l, r_l = 1.0, -0.02, 0.02
    out = g.step(0, (0.0, 0.0), (0.0, 0.0, 0.0), (u_l, v_l, r_l))
    ref = out.reference
    L2 = 50.0
    np.testing.assert_allclose(ref.u_d, math.sqrt(u_l ** 2 + v_l ** 2 + r_l ** 2 * L2))
    assert ref.r_d == r_l and ref.v_d == 0.0
    np.testing.assert_allclose(ref.vdot_d, -formation.model.c * ref.u_d * r_l)
    # v_fd is integrated by its own dynamics towards -c u r / b (u from the radicand)
    for k in range(1, 6000):
        ref = g.step(k, (0.0, 0.0), (0.0, 0.0, 0.0), (u_l, v_l, r_l)).reference
    b, c = formation.model.b, formation.model.c
    np.testing.assert_allclose(ref.v_d, -c * ref.u_d * r_l / b, rtol=1e-6)
    np.testing.assert_allclose(ref.u_d ** 2 + ref.v_d ** 2, u_l ** 2 + v_l ** 2 + r_l ** 2 * L2,
                               rtol=1e-12)
    np.testing.assert_allclose(ref.udot_d, -ref.v_d * ref.vdot_d / ref.u_d, rtol=1e-12)


def test_leader_at_rest_gives_zero_speeds(formation):
    g = FollowerGuidance(formation, 'follower_2')
    ref = g.step(0, (20.0, 20.0), (15.0, 15.0, 0.7)).reference
    assert (ref.u_d, ref.v_d, ref.r_d, ref.udot_d) == (0.0, 0.0, 0.0, 0.0)


def test_guidance_errors(formation):
    with pytest.raises(GuidanceError) as info:
        FollowerGuidance(formation, 'leader')
    assert isinstance(info.value, AuvEtcError)
    from dataclasses import replace
    with pytest.raises(GuidanceError):
        FollowerGuidance(replace(formation, los=LosConfig(1.0, 1.0)), 'follower_1')
    g = FollowerGuidance(formation, 'follower_1')
    with pytest.raises(GuidanceError):
        g.step(2, (0, 0), (0, 0, 0))


def test_broadcaster_joint_trigger(formation):
    bc = LeaderBroadcaster(formation)
    assert bc.step(0, (0, 0, 0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    assert bc.step(1, (0, 0, 0, 0.004, 0.0, 0.0)) is None
    assert bc.step(2, (0, 0, 0, 0.004, 0.0, 0.005)) == (0.004, 0.0, 0.005)
    assert bc.broadcasts == 2 and bc.broadcast_steps == [0, 2]
    cont = LeaderBroadcaster(load_scenario('formation'))
    assert all(cont.step(k, (0, 0, 0, 1.0, 0.0, 0.0)) is not None for k in range(3))


def test_step_raw_is_step_flattened(formation):
    """The engine's flat path and the nodes' named path give the very same numbers."""
    named, flat = (FollowerGuidance(formation, 'follower_2') for _ in range(2))
    rng = np.random.default_rng(7)
    for k in range(50):
        own = tuple(rng.normal(size=6) * 10)
        leader = tuple(rng.normal(size=3) * 10)
        hat = tuple(rng.normal(size=3))
        g = named.step(k, own, leader, hat)
        r = flat.step_raw(k, own, leader, hat)
        assert tuple(g.reference) == r[:9]
        assert g.slot == r[:2] and g.los_error == r[9:11] and g.leader_velocity == r[11:]
    assert named.v_fd == flat.v_fd


# -- formation.guidance: slot (issue 17) ---------------------------------------------------
def _slot_ref(leader_pose, follower_xy, velocity, v_fd, offset, dt=0.01, delta=3.0):
    from auv_formation.kernels import slot_reference

    b, c = 0.561, 0.604
    if follower_xy is None:                # on the slot: no cross-track term
        follower_xy = slot_position(leader_pose, offset)
    return slot_reference(*leader_pose, *follower_xy, *velocity, v_fd, *offset, b, c, dt,
                          delta)


@pytest.mark.parametrize('psi_l', [0.0, 0.7, -2.5])
def test_slot_reference_of_a_stopped_leader_is_a_fixed_pose(psi_l):
    leader, offset = (30.0, 20.0, psi_l), (-5.0, 5.0)
    r = _slot_ref(leader, (0.0, 0.0), (0.0, 0.0, 0.0), 0.0, offset)
    xs, ys = slot_position(leader, offset)
    np.testing.assert_array_equal(r[:9], (xs, ys, psi_l, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert r[11] == 0.0
    # a sway left over from a turn decays as e^{-b t}: v_fd' = -b v_fd (RK4, S = 0)
    r = _slot_ref(leader, (0.0, 0.0), (0.0, 0.0, 0.0), 0.2, offset, dt=0.01)
    np.testing.assert_allclose(r[11], 0.2 * math.exp(-0.561 * 0.01), rtol=1e-10)


def test_slot_reference_on_a_straight_line_is_the_leaders_motion():
    leader, offset = (1.0, 2.0, 0.3), (-5.0, -5.0)
    r = _slot_ref(leader, None, (1.5, 0.0, 0.0), 0.0, offset)
    np.testing.assert_allclose(r[2:9], (0.3, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0), atol=1e-15)


@pytest.mark.parametrize('along', [0.0, -4.0, 7.5])
@pytest.mark.parametrize('delta', [3.0, 1.5])
def test_slot_reference_steers_back_to_the_slot_s_line(along, delta):
    """Lookahead-based steering on the slot's line, by hand: leader at (10, 0) heading
    pi/2 at 1 m/s, offset (0, -4) (4 m to its right), so the slot is (14, 0) and moves
    along +y (chi_s = pi/2). A follower at (14 + 3, along) is e = -(17 - 14) sin(pi/2)
    = -3 m off the line, whatever its along-track place: psi_fd = pi/2 - atan(-3 / Delta)
    (pi/2 + pi/4 for Delta = 3: it turns left, towards the line)."""
    r = _slot_ref((10.0, 0.0, math.pi / 2), (17.0, along), (1.0, 0.0, 0.0), 0.0,
                  (0.0, -4.0), delta=delta)
    np.testing.assert_allclose(r[:2], (14.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(r[2], math.pi / 2 + math.atan(3.0 / delta), rtol=1e-14)
    np.testing.assert_allclose(r[3:6], (1.0, 0.0, 0.0), atol=1e-15)


def test_slot_reference_of_a_slot_at_rest_has_no_cross_track_term():
    """Below SLOT_MIN_SPEED the course is undefined: the leader's heading, however far
    off the follower is."""
    from auv_formation.kernels import SLOT_MIN_SPEED

    slow = 0.99 * SLOT_MIN_SPEED
    r = _slot_ref((0.0, 0.0, 0.4), (20.0, -30.0), (slow, 0.0, 0.0), 0.0, (-5.0, 5.0))
    assert r[2] == 0.4
    r = _slot_ref((0.0, 0.0, 0.4), (20.0, -30.0), (1.01 * SLOT_MIN_SPEED, 0.0, 0.0), 0.0,
                  (-5.0, 5.0))
    assert abs(r[2] - 0.4) > 0.5


@pytest.mark.parametrize('seed', range(5))
def test_slot_reference_moves_with_the_rigid_slot(seed):
    """Whatever the sway v_fd, the reference's world velocity R(psi_fd) (u_fd, v_fd) is
    the rigid slot's, R(psi_l) (u_l - r_l L_y, v_l + r_l L_x): same speed (S exact, not
    (122)'s approximation) and course (the heading takes the drift angle off), for a
    follower on the slot's line."""
    rng = np.random.default_rng(seed)
    u_l, v_l, r_l = rng.uniform(0.2, 2.0), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)
    offset = tuple(rng.uniform(-50, 50, 2))
    psi_l = rng.uniform(-3, 3)
    v_fd = rng.uniform(-0.2, 0.2)
    r = _slot_ref((0.0, 0.0, psi_l), None, (u_l, v_l, r_l), v_fd, offset)
    psi_fd, u_fd = r[2], r[3]
    assert r[4] == v_fd and r[5] == r_l and r[8] == 0.0

    def world(psi, u, v):
        return np.array([math.cos(psi) * u - math.sin(psi) * v,
                         math.sin(psi) * u + math.cos(psi) * v])
    np.testing.assert_allclose(world(psi_fd, u_fd, v_fd),
                               world(psi_l, u_l - r_l * offset[1], v_l + r_l * offset[0]),
                               rtol=1e-12, atol=1e-12)
    # the sway follows (40): vdot_fd = -c u_fd r_fd - b v_fd
    np.testing.assert_allclose(r[7], -0.604 * u_fd * r_l - 0.561 * v_fd, rtol=1e-12)


def test_follower_guidance_runs_the_slot_kernel():
    sc = load_scenario('formation_etc', ['formation.guidance=slot'])
    g = FollowerGuidance(sc, 'follower_1')
    out = g.step(0, (10.0, 10.0), (15.0, 15.0, 0.7), (0.0, 0.0, 0.0))
    xs, ys = slot_position((15.0, 15.0, 0.7), g.offset)
    np.testing.assert_allclose(out.reference[:3], (xs, ys, 0.7))
    assert out.slot == (xs, ys) and out.leader_velocity == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('guidance', ['slot', 'los', 'ilos'])
def test_a_stopping_formation_s_slot_is_its_station_at_the_goal(guidance):
    """The leader's goal (30, 20, 0.5) and follower_1's offset (-5, -5): the station is
    (30 - 5 cos 0.5 + 5 sin 0.5, 20 - 5 sin 0.5 - 5 cos 0.5) = (28.009215, 13.214959), by
    hand, whatever the sonar sees of the leader and whatever it broadcasts."""
    sc = load_scenario('formation_stabilize', [f'formation.guidance={guidance}'])
    assert sc.formation_goal == (30.0, 20.0, 0.5)
    g = FollowerGuidance(sc, 'follower_1')
    station = (28.009215, 13.214959)
    for k, (sonar, velocity) in enumerate([((15.0, 15.0, 0.7), (0.0, 0.0, 0.0)),
                                           ((29.0, 21.0, 0.1), (0.4, -0.1, 0.2))]):
        out = g.step(k, (10.0, 10.0), sonar, velocity)
        np.testing.assert_allclose(out.slot, station, atol=1e-6)
        np.testing.assert_allclose(out.reference.x_d, station[0], atol=1e-6)
        # the received broadcast is reported, not used: the station does not move
        assert out.leader_velocity == velocity
        assert out.reference.u_d == 0.0 and out.reference.r_d == 0.0
    if guidance == 'slot':
        assert out.reference.psi_d == pytest.approx(0.5)
    # a trajectory has no goal: no station
    assert load_scenario('formation_etc').formation_goal is None


# -- communication_trigger.signal: reference (issue 17) ------------------------------------
def test_a_leader_with_a_goal_broadcasts_once():
    sc = load_scenario('formation_stabilize')
    bc = LeaderBroadcaster(sc)
    sent = [bc.step(k, (0.0, 0.0, 0.0, 0.3 * math.sin(k), 0.1, -0.2)) for k in range(1000)]
    assert sent[0] == (0.0, 0.0, 0.0) and all(s is None for s in sent[1:])


def test_reference_signal_fires_where_the_plan_changes(tmp_path):
    """formation_etc's reference: u_d = 1, r_d = 0, then r_d = 0.02 from 100 s; v_d of (48)
    obeys v' = -c u r - b v, v = v_inf (1 - e^{-b (t - 100)}): the joint rule (124)-(126) on
    that closed form, by hand, gives the events the engine's broadcaster takes."""
    from auv_sim.engine import run_scenario

    sc = load_scenario('formation_etc', ['communication_trigger.signal=reference'])
    b, c, dt = sc.model.b, sc.model.c, sc.dt
    A, B = sc.communication_trigger.A, sc.communication_trigger.B
    v_inf = -c * 1.0 * 0.02 / b
    held, expected = (1.0, 0.0, 0.0), [0]
    for k in range(1, sc.steps + 1):
        r = 0.0 if k < 10000 else 0.02
        v = 0.0 if k <= 10000 else v_inf * (1.0 - math.exp(-b * (k * dt - 100.0)))
        value = (1.0, v, r)
        if any(abs(value[i] - held[i]) >= A[i] * abs(held[i]) + B[i] for i in range(3)):
            expected.append(k)
            held = value
    rec = run_scenario(sc)
    assert rec.formation.broadcast_steps.tolist() == expected      # [0, 10000, 10048, ...]
    assert len(expected) == 6


# -- formation.guidance: ilos (integral LOS, Borhaug et al. 2008) --------------------------
def _ideal_vehicle_on_the_slot_line(U, V_y, sigma, k_D1=3.0, dt=0.05, T=1500.0):
    """The kernel in a closed loop with an ideal kinematic vehicle: heading = psi_fd at
    every step, speed U through the water along it, a current V_y across the slot line
    (leader fixed at the origin heading along x, offset (-5, 2): the line y = 2); k_D2 = 0,
    so Delta = k_D1. Returns the last (e_y, y_int)."""
    from auv_formation.kernels import ilos_heading

    leader, (Lx, Ly) = (0.0, 0.0, 0.0), (-5.0, 2.0)
    x, y, y_int = -5.0, 4.0, 0.0                      # 2 m off the line, at rest in y_int
    for _ in range(int(round(T / dt))):
        _, _, psi, _, e_y, y_int = ilos_heading(*leader, x, y, Lx, Ly, k_D1, 0.0, sigma,
                                                y_int, dt)
        x += dt * U * math.cos(psi)
        y += dt * (U * math.sin(psi) + V_y)
    return e_y, y_int


@pytest.mark.parametrize('V_y, U, sigma', [(0.2, 1.0, 0.25), (-0.3, 1.0, 0.1),
                                           (0.5, 1.5, 0.5), (0.1, 0.5, 0.05),
                                           (-0.6, 1.0, 0.3)])
def test_ilos_steady_state_in_a_cross_current_is_the_papers(V_y, U, sigma):
    """At equilibrium the cross-track rate U sin(psi - gamma) + V_y is 0 with
    tan(psi - gamma) = -sigma y_int / Delta: e_y -> 0 and
    sigma y_int -> Delta V_y / sqrt(U^2 - V_y^2) (the crab angle into the current)."""
    delta = 3.0
    e_y, y_int = _ideal_vehicle_on_the_slot_line(U, V_y, sigma, k_D1=delta)
    np.testing.assert_allclose(e_y, 0.0, atol=1e-9)
    np.testing.assert_allclose(sigma * y_int, delta * V_y / math.sqrt(U * U - V_y * V_y),
                               rtol=1e-8)
    # LOS (sigma = 0) keeps that very distance as its cross-track error instead
    e_los, _ = _ideal_vehicle_on_the_slot_line(U, V_y, 0.0, k_D1=delta, T=300.0)
    np.testing.assert_allclose(e_los, delta * V_y / math.sqrt(U * U - V_y * V_y), rtol=1e-8)


def test_ilos_single_step_by_hand():
    """Leader at the origin heading along x, no offset, follower at (1, 2): e = (1, 2),
    sgn(e_x - e_y) = -1 so Delta = 3 - 1 = 2; sigma = 0.5, y_int = 2: z = 3."""
    from auv_formation.kernels import ilos_heading

    sigma, y0, dt = 0.5, 2.0, 0.1
    x_fd, y_fd, psi, e_x, e_y, y1 = ilos_heading(0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.0, 3.0,
                                                 1.0, sigma, y0, dt)
    assert (x_fd, y_fd, e_x, e_y) == (0.0, 0.0, 1.0, 2.0)
    np.testing.assert_allclose(psi, -math.atan(3.0 / 2.0), rtol=1e-15)

    def rate(yi):                           # Delta e_y / ((e_y + sigma y_int)^2 + Delta^2)
        return 2.0 * 2.0 / ((2.0 + sigma * yi) ** 2 + 4.0)
    assert rate(y0) == 4.0 / 13.0
    k1 = rate(y0)
    k2 = rate(y0 + dt / 2 * k1)
    k3 = rate(y0 + dt / 2 * k2)
    k4 = rate(y0 + dt * k3)
    np.testing.assert_allclose(y1, y0 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-15)
    # and the exact step with e_y held: z = e_y + sigma y_int solves
    # z^3 + 3 Delta^2 z = z_0^3 + 3 Delta^2 z_0 + 3 sigma Delta e_y dt, z = 2 Delta sinh(theta)
    q = 3.0 ** 3 + 3 * 4.0 * 3.0 + 3 * sigma * 2.0 * 2.0 * dt
    z1 = 2 * 2.0 * math.sinh(math.asinh(q / (2 * 2.0 ** 3)) / 3)
    np.testing.assert_allclose(y1, (z1 - 2.0) / sigma, rtol=1e-9)
    assert abs(y1 - (z1 - 2.0) / sigma) < 1e-8 * (y1 - y0)   # RK4's error: tiny of the step


@pytest.mark.parametrize('seed', range(3))
def test_ilos_with_sigma_zero_is_los_bit_for_bit(seed):
    from auv_formation.kernels import ilos_heading, slot_and_los

    rng = np.random.default_rng(seed)
    y_int = 0.0
    for _ in range(200):
        args = tuple(float(v) for v in rng.normal(size=7) * 10)
        got = ilos_heading(*args, 3.0, 1.0, 0.0, y_int, 0.01)
        assert got[:5] == slot_and_los(*args, 3.0, 1.0)
        y_int = got[5]
    assert y_int != 0.0                     # the state moved; it weighs nothing at sigma = 0


def test_ilos_with_sigma_zero_runs_the_thesis_formation_bit_for_bit():
    from auv_sim.engine import run_scenario

    sea = ['duration=30', 'current={kind: constant, speed: 0.2, direction: 1.5707963267948966}',
           'actuator_trigger.kind=relative']
    los = run_scenario(load_scenario('formation_etc', sea))
    ilos = run_scenario(load_scenario('formation_etc', sea + [
        'formation.guidance=ilos', 'formation.ilos.sigma=0']))
    for name, v in los.vehicles.items():
        np.testing.assert_array_equal(ilos.vehicles[name].state, v.state, err_msg=name)
        np.testing.assert_array_equal(ilos.vehicles[name].reference, v.reference)
    np.testing.assert_array_equal(ilos.formation.broadcast_steps, los.formation.broadcast_steps)


def test_follower_guidance_holds_the_integral_state():
    sc = load_scenario('formation_etc', ['formation.guidance=ilos', 'formation.ilos.sigma=0.4'])
    g = FollowerGuidance(sc, 'follower_1')
    assert (g.kind, g.sigma, g.y_int) == ('ilos', 0.4, 0.0)
    leader = (15.0, 15.0, 0.7)
    xs, ys = slot_position(leader, g.offset)
    # 1 m to the left of the slot line (leader frame y): y_int grows, psi_fd turns right
    own = (xs - math.sin(0.7), ys + math.cos(0.7))
    first = g.step(0, own, leader, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(first.los_error, (0.0, 1.0), atol=1e-12)
    assert g.y_int > 0.0
    for k in range(1, 100):
        before = g.y_int
        out = g.step(k, own, leader, (1.0, 0.0, 0.0))
    # psi_fd = psi_l - atan((e_y + sigma y_int) / Delta), Delta = 3 - 1: further right as
    # y_int grows
    assert out.reference.psi_d < first.reference.psi_d < 0.7
    np.testing.assert_allclose(out.reference.psi_d,
                               0.7 - math.atan((out.los_error[1] + 0.4 * before) / 2.0),
                               rtol=1e-14)
    # the virtual-structure speeds are LOS's (122)
    assert (out.reference.u_d, out.reference.v_d, out.reference.r_d) == (1.0, 0.0, 0.0)
    bad = load_scenario('formation_etc')
    from dataclasses import replace
    from auv_sim.scenario import IlosConfig
    with pytest.raises(GuidanceError, match='formation.ilos.sigma'):
        FollowerGuidance(replace(bad, ilos=IlosConfig(-1.0)), 'follower_1')
