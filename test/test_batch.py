"""Batched engine (auv_sim.batch) against the scalar engine: same event steps, same states,
same summary; refusals; the compile cache's freshness stamp."""

import numpy as np
import pytest

from auv_sim import batch, batch_pack
from auv_sim.batch import BatchUnsupported, run_batch
from auv_sim.engine import Diverged, run_scenario
from auv_sim.results.record import CHANNELS
from auv_sim.scenario import AuvEtcError, load_scenario, preset_names
from auv_sim.results.summary import summarize

#: What the issue asks of the batch: states within 1e-9 of the scalar engine's.
STATE_ATOL = 1e-9
#: Summary fields the batch gives exactly (not within 1e-12): event counts and intervals;
#: the chattering figure (sign counts, and a total variation the loop adds in step order
#: as the summary accumulates it) and the slot demand (counts, maxima, one sqrt) of
#: auv_sim.results.kernels, the same correctly rounded operations on the same states.
EXACT_VEHICLE_FIELDS = ('actuator_updates', 'chattering_after_150s')
EXACT_FORMATION_FIELDS = ('slot_demand',)

#: Every preset (the acoustic ones, current, mismatch and noise included), 20 s, and
#: trigger variants of them.
CASES = [(p, []) for p in preset_names()] + [
    ('formation_etc', ['actuator_trigger.kind=relative']),
    ('formation_etc', ['actuator_trigger.kind=relative', 'actuator_trigger.min_interval=0.05',
                       'communication_trigger.min_interval=0.1']),
    ('formation', ['actuator_trigger.kind=periodic', 'communication_trigger.kind=periodic',
                   'communication_trigger.period=0.5']),
    ('track_etc', ['actuator_trigger.C=[0.05,0.2]', 'actuator_trigger.D=[0.01,0.001]']),
    ('formation_etc', ['plant_model.scale=1.05']),
    # Girard's dynamic rule on both triggers (issue 18.3), decay 0 and > 0, eta0 > 0,
    # min_interval, theta below dt (eta may go negative), on the sea preset too
    ('formation_etc', ['actuator_trigger.kind=dynamic', 'communication_trigger.kind=dynamic']),
    ('formation_etc', ['actuator_trigger.kind=dynamic', 'actuator_trigger.theta=0.05',
                       'actuator_trigger.decay=0', 'actuator_trigger.eta0=0.01',
                       'actuator_trigger.min_interval=0.05',
                       'communication_trigger.kind=dynamic', 'communication_trigger.theta=3',
                       'communication_trigger.decay=0.2', 'communication_trigger.eta0=0.02',
                       'communication_trigger.min_interval=0.1']),
    ('track_etc', ['actuator_trigger.kind=dynamic', 'actuator_trigger.theta=0.001']),
    ('formation_etc_sea', ['actuator_trigger.kind=dynamic',
                           'communication_trigger.kind=dynamic']),
]


def _random_points(n, seed):
    """Sweep points of formation_etc: both triggers' thresholds, min intervals, periods,
    initial states and offsets drawn at random."""
    return [load_scenario('formation_etc', ov) for ov in _random_overrides(n, seed)]


def _random_overrides(n, seed):
    """The overrides of :func:`_random_points`."""
    gen = np.random.default_rng(seed)

    class rng:                        # plain floats and strs (repr of np.float64 is no YAML)
        @staticmethod
        def uniform(lo, hi, size=None):
            x = gen.uniform(lo, hi, size)
            return float(x) if size is None else [float(v) for v in x]

        @staticmethod
        def choice(items):
            return items[int(gen.integers(len(items)))]

    out = []
    for _ in range(n):
        C = rng.uniform(0.0, 0.3, 2)
        D = rng.uniform(0.0, 0.02, 2)
        A = rng.uniform(0.0, 0.05, 3)
        B = rng.uniform(0.0, 0.02, 3)
        x1 = rng.uniform(5, 15, 2)
        ov = ['duration=30',
              f'actuator_trigger.kind={rng.choice(["relative", "dynamic", "periodic"])}',
              f'actuator_trigger.C=[{C[0]!r},{C[1]!r}]',
              f'actuator_trigger.D=[{D[0]!r},{D[1]!r}]',
              f'actuator_trigger.min_interval={rng.choice([0.0, 0.02, 0.1])!r}',
              f'actuator_trigger.period={rng.uniform(0.02, 0.5)!r}',
              f'communication_trigger.kind={rng.choice(["joint", "dynamic", "periodic"])}',
              f'communication_trigger.A=[{A[0]!r},{A[1]!r},{A[2]!r}]',
              f'communication_trigger.B=[{B[0]!r},{B[1]!r},{B[2]!r}]',
              f'communication_trigger.min_interval={rng.choice([0.0, 0.3])!r}',
              f'communication_trigger.period={rng.uniform(0.1, 3.0)!r}',
              f'vehicles.follower_1.initial_state=[{x1[0]!r},{x1[1]!r},'
              f'{rng.uniform(-3, 3)!r},{rng.uniform(0, 1)!r},0.0,0.0]',
              f'vehicles.leader.initial_state.2={rng.uniform(-3, 3)!r}',
              f'vehicles.follower_2.offset=[{rng.uniform(-8, 8)!r},{rng.uniform(-8, 8)!r}]']
        out.append(ov)
    return out


def _compare(scenario, result):
    """Event steps identical, final states within STATE_ATOL, summaries equal; returns the
    largest |state difference|."""
    rec = run_scenario(scenario)
    worst = 0.0
    for name, v in rec.vehicles.items():
        for ch in CHANNELS:
            steps = (np.arange(scenario.steps + 1) if not v.actuator_trigger else v.events[ch])
            np.testing.assert_array_equal(result['events'][name][ch], steps,
                                          err_msg=f'{name} {ch}')
        np.testing.assert_allclose(result['final_state'][name], v.state[-1], rtol=0,
                                   atol=STATE_ATOL, err_msg=name)
        worst = max(worst, float(np.max(np.abs(np.subtract(result['final_state'][name],
                                                           v.state[-1])))))
    if rec.formation is not None:
        np.testing.assert_array_equal(result['broadcast_steps'], rec.formation.broadcast_steps)
        # an acoustic link: every follower's deliveries, at the same steps, of the same samples
        assert ('deliveries' in result) == (scenario.channel.kind == 'acoustic')
        for name, link in rec.formation.followers.items():
            if link.delivery_steps is not None:
                got_dl = result['deliveries'][name]
                np.testing.assert_array_equal(got_dl['delivery_steps'], link.delivery_steps)
                np.testing.assert_array_equal(got_dl['sample_steps'], link.received_steps)
    expected = summarize(rec)
    got = {k: v for k, v in result.items() if k not in ('events', 'broadcast_steps',
                                                        'final_state', 'deliveries')}
    assert got.keys() == expected.keys()
    for key in ('scenario', 'steps', 'dt', 'duration', 'communication', 'warnings'):
        assert got.get(key) == expected.get(key), key
    for name, entry in expected['vehicles'].items():
        # exact: counts, and sums taken in step order of correctly rounded terms
        for field in EXACT_VEHICLE_FIELDS:
            assert got['vehicles'][name].get(field) == entry.get(field), f'{name} {field}'
        for field, value in entry.items():
            if field not in EXACT_VEHICLE_FIELDS:
                np.testing.assert_allclose(got['vehicles'][name][field], value, rtol=1e-12,
                                           atol=1e-12, err_msg=f'{name} {field}')
    for name, entry in expected.get('formation', {}).items():
        assert got['formation'][name].keys() == entry.keys()
        for field, value in entry.items():
            if field in EXACT_FORMATION_FIELDS:
                assert got['formation'][name][field] == value, f'{name} {field}'
            elif value is None:
                assert got['formation'][name][field] is None
            else:
                # the mean after 150 s is summed in another order
                np.testing.assert_allclose(got['formation'][name][field], value, rtol=1e-12,
                                           err_msg=f'{name} {field}')
    return worst


def test_every_preset_and_trigger_variant_in_one_batch():
    scenarios = [load_scenario(p, ov + ['duration=20']) for p, ov in CASES]
    # one call: single AUVs and formations, different references, mixed in one batch
    results = run_batch(scenarios, keep_events=True, final_states=True)
    worst = max(_compare(sc, r) for sc, r in zip(scenarios, results))
    assert worst <= STATE_ATOL


def test_random_sweep_points_match_the_scalar_engine():
    scenarios = _random_points(12, seed=11)
    results = run_batch(scenarios, keep_events=True, final_states=True, chunk=5)
    counts = []
    for sc, r in zip(scenarios, results):
        _compare(sc, r)
        counts.append(r['communication']['leader_velocity']['messages'])
    assert len(set(counts)) > 6           # the points really differ


def test_batch_is_bit_identical_on_formation_etc():
    # numba compiles the kernels with fastmath off (no FMA contraction, no reassociation)
    # and calls the same libm: not only within 1e-9, every bit of the state agrees
    sc = load_scenario('formation_etc', ['duration=60', 'actuator_trigger.kind=relative'])
    r = run_batch([sc], final_states=True)[0]
    rec = run_scenario(sc)
    for name, v in rec.vehicles.items():
        assert r['final_state'][name] == list(v.state[-1]), name


CURRENT_GM = ('current={kind: gauss_markov, speed: 0.2, direction: 1.0, '
              'speed_time_constant: 60.0, direction_time_constant: 100.0, speed_std: 0.1, '
              'direction_std: 0.3, seed: 4}')
NOISE = ('sensor_noise={odometry: {x: 0.1, y: 0.1, psi: 0.01, u: 0.02, v: 0.02, r: 0.002}, '
         'sonar: {x: 0.5, y: 0.5, psi: 0.02, dropout: 0.3}, seed: 3}')


@pytest.mark.parametrize('preset,overrides', [
    ('formation_etc', ['current={kind: constant, speed: 0.2, direction: 1.0}']),
    ('formation_etc', [CURRENT_GM]),
    ('formation_etc', [NOISE]),
    # the sea of formation_etc_sea with the ideal link; one noisy channel only, the others
    # returned bit for bit
    ('formation_etc', ['plant_model.scale=1.05',
                       'current={kind: constant, speed: 0.2, direction: 1.5707963267948966}',
                       'sensor_noise={odometry: {x: 0.1, psi: 0.01}, sonar: {y: 0.5, '
                       'dropout: 0.05}, seed: 2}']),
    ('track_etc', [NOISE]),
    ('track_etc', [CURRENT_GM]),
])
def test_current_and_sensor_noise_bit_for_bit(preset, overrides):
    # the current's and the sensors' draws come from the scalar engine's own generators
    # (OceanCurrent, SensorNoise.for_vehicle streams), the arithmetic from the same plain
    # functions: not only within 1e-9, every bit of the state agrees
    sc = load_scenario(preset, overrides + ['duration=30', 'actuator_trigger.kind=relative'])
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    assert _compare(sc, r) == 0.0


COMPENSATE = 'current_compensation={kind: observer, vehicles: %s}'


@pytest.mark.parametrize('preset,overrides', [
    ('formation_etc', [COMPENSATE % 'leader',
                       'current={kind: constant, speed: 0.2, direction: 1.0}']),
    ('formation_etc', [COMPENSATE % 'all', CURRENT_GM, NOISE]),
    ('formation_etc', [COMPENSATE % 'followers', 'current_compensation.min_speed=0.5']),
    ('track_etc', [COMPENSATE % 'leader', CURRENT_GM]),
    ('stabilize_etc', [COMPENSATE % 'leader',
                       'current={kind: constant, speed: 0.1, direction: 2.0}']),
])
def test_current_compensation_bit_for_bit(preset, overrides):
    # the observer's Kalman filter and the water reference are the scalar controller's
    # kernels: every bit of the state agrees, whichever vehicles compensate
    sc = load_scenario(preset, overrides + ['duration=30', 'actuator_trigger.kind=relative'])
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    assert _compare(sc, r) == 0.0


@pytest.mark.parametrize('preset,overrides', [
    ('formation_etc', ['navigation_filter.kind=ekf', NOISE]),
    ('formation_etc', ['navigation_filter.kind=ekf', NOISE, COMPENSATE % 'all',
                       'current={kind: constant, speed: 0.2, direction: 1.0}']),
    ('formation_etc', ['navigation_filter.kind=ekf', 'formation.guidance=slot']),
    ('track_etc', ['navigation_filter.kind=ekf', NOISE, CURRENT_GM,
                   'plant_model.scale=1.05']),
    # the trackers re-run over each broadcast's age: one step over the ideal link, seconds
    # over the acoustic one
    ('formation_etc', ['navigation_filter.kind=ekf', 'navigation_filter.broadcast_age=sample',
                       NOISE]),
    ('formation_etc_sea', ['navigation_filter.kind=ekf',
                           'navigation_filter.broadcast_age=sample']),
])
def test_navigation_filter_bit_for_bit(preset, overrides):
    # the vehicles' extended Kalman filters and the followers' trackers of the leader are
    # the scalar objects' kernels on the same flat buffers: every bit agrees
    sc = load_scenario(preset, overrides + ['duration=20', 'actuator_trigger.kind=relative'])
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    assert _compare(sc, r) == 0.0


ILOS = ['formation.guidance=ilos']


@pytest.mark.parametrize('preset,overrides', [
    ('formation_etc', ILOS + ['current={kind: constant, speed: 0.2, '
                              'direction: 1.5707963267948966}']),
    ('formation_etc', ILOS + ['formation.ilos.sigma=0.3', 'formation.los.k_D2=0',
                              CURRENT_GM, NOISE]),
    # the acoustic link, mismatch, noise and a current of the sea preset; three followers
    ('formation_etc_sea', ILOS + ['vehicles.follower_3={initial_state: [5.0, 18.0, 0.7, '
                                  '0.0, 0.0, 0.0], offset: [-10.0, 0.0]}']),
])
def test_integral_los_bit_for_bit(preset, overrides):
    # formation.guidance: ilos, its integral state y_int per follower and sigma in the
    # guidance row: the scalar engine's states to the last bit, in one call with a LOS and
    # a slot run of the same sea
    sc = load_scenario(preset, overrides + ['duration=40', 'actuator_trigger.kind=relative'])
    others = [load_scenario(preset, overrides + ['duration=40', f'formation.guidance={g}'])
              for g in ('los', 'slot')]
    results = run_batch([others[0], sc, others[1]], keep_events=True, final_states=True)
    for run, r in zip([others[0], sc, others[1]], results):
        assert _compare(run, r) == 0.0
    rec = run_scenario(sc)
    for name, v in rec.vehicles.items():
        assert results[1]['final_state'][name] == list(v.state[-1]), name
    # ILOS did steer differently from LOS
    assert results[1]['final_state']['follower_1'] != results[0]['final_state']['follower_1']


@pytest.mark.parametrize('guidance', ['slot', 'los', 'ilos'])
def test_a_stopping_formation_s_stations_bit_for_bit(guidance):
    # the leader's reference a goal: every follower's slot is its station at the goal
    # (Scenario.formation_goal), the same in both engines, with noisy sensors and the
    # navigation filter too (the station, exact, is the record's slot then)
    runs = [load_scenario('formation_stabilize', [f'formation.guidance={guidance}',
                                                  'duration=40', *extra])
            for extra in ([], [NOISE, 'navigation_filter.kind=ekf'])]
    results = run_batch(runs, keep_events=True, final_states=True)
    for run, r in zip(runs, results):
        assert _compare(run, r) == 0.0


def test_acoustic_runs_split_into_calls_within_the_table_budget(monkeypatch):
    # a budget of one acoustic run's tables (loss draws, deliveries): every acoustic run
    # gets a call of its own, the ideal one joins the call before it; the results are the
    # scalar engine's whatever the split (noise and current: drawn in the loop, no tables)
    sea = [load_scenario('formation_etc_sea', [f'channel.seed={s}', f'sensor_noise.seed={s}',
                                               CURRENT_GM, 'duration=10']) for s in (1, 2, 3)]
    ideal = [load_scenario('formation_etc', [NOISE, 'duration=10'])]
    runs = [sea[0], ideal[0], sea[1], sea[2]]
    assert batch_pack.table_doubles(ideal[0]) == 0
    monkeypatch.setattr(batch, 'TABLE_BUDGET', batch_pack.table_doubles(sea[0]))
    calls = list(batch._calls(runs, range(4), 256))
    assert calls == [[0, 1], [2], [3]]
    results = run_batch(runs, keep_events=True, final_states=True)
    for sc, r in zip(runs, results):
        assert _compare(sc, r) == 0.0
    sent = [r['broadcast_steps'].size for r in results]
    assert len(set(sent[i] for i in (0, 2, 3))) > 1          # the seeds really differ


def test_random_sweep_points_at_sea_match_the_scalar_engine():
    # the sweep points of test_random_sweep_points_match_the_scalar_engine, each in a
    # current and with noisy sensors of its own seeds
    gen = np.random.default_rng(5)
    scenarios = []
    for ov in _random_overrides(6, seed=23):
        speed, direction = float(gen.uniform(0, 0.4)), float(gen.uniform(-3, 3))
        kind = (f'current={{kind: constant, speed: {speed!r}, direction: {direction!r}}}'
                if gen.random() < 0.5 else
                CURRENT_GM.replace('seed: 4', f'seed: {int(gen.integers(100))}'))
        noise = NOISE.replace('seed: 3', f'seed: {int(gen.integers(100))}')
        scenarios.append(load_scenario('formation_etc', ov + [kind, noise]))
    results = run_batch(scenarios, keep_events=True, final_states=True, chunk=4)
    for sc, r in zip(scenarios, results):
        assert _compare(sc, r) == 0.0


GILBERT_ELLIOTT = ('channel.loss={model: gilbert_elliott, p_good_to_bad: 0.05, '
                   'p_bad_to_good: 0.3, loss_good: 0.02, loss_bad: 0.6}')


@pytest.mark.parametrize('preset,overrides', [
    ('formation_etc_acoustic', ['duration=60']),
    ('formation_etc_sea', ['duration=60']),
    # a 5000 bps modem (0.41 s frames: the queue of one at work) losing packets in bursts
    ('formation_etc_acoustic', ['duration=30', 'channel.modem=modem_5000', GILBERT_ELLIOTT]),
    # no loss draws at all; every frame delivered
    ('formation_etc_acoustic', ['duration=30', 'channel.modem=modem_500',
                                'channel.loss={model: none}']),
    # a range cutoff inside the formation: follower_2 (offset 10 m) is out of range
    ('formation_etc_acoustic', ['duration=30', 'channel.modem=modem_500',
                                'channel.max_range=9', 'channel.processing_delay=0.05']),
    # three followers whose name order (the link's draw order) is not the scenario's
    ('formation_etc_sea', ['duration=40', 'vehicles.follower_10={initial_state: [5.0, 18.0, '
                           '0.7, 0.0, 0.0, 0.0], offset: [-10.0, 0.0]}',
                           'channel.modem=modem_500', 'channel.loss={model: bernoulli, '
                           'p: 0.3}']),
])
def test_acoustic_link_bit_for_bit(preset, overrides):
    # the link's timing, queue and losses are auv_sim.sea.channel's own plain functions
    # (link_offer/advance/resolve), compiled; its loss uniforms those of
    # default_rng(channel.seed) in frame order: the same deliveries at the same steps, the
    # same states to the last bit, the same summary's channel block
    sc = load_scenario(preset, overrides)
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    assert _compare(sc, r) == 0.0
    ch = r['communication']['channel']
    assert ch['sent'] > 10 and ch['offered'] >= ch['sent']
    if 'channel.max_range=9' in overrides:
        assert ch['lost_range']['follower_2'] > 0 and ch['lost_range']['follower_1'] == 0
    if 'modem_5000' in ' '.join(overrides):
        assert ch['superseded'] > 0 and sum(ch['lost'].values()) > 0


def test_random_sweep_points_on_an_acoustic_link_at_sea():
    # sweep points of formation_etc over every modem, loss model and seed, some with a
    # current and noisy sensors, in one batch with ideal runs
    gen = np.random.default_rng(8)
    scenarios = []
    for n, ov in enumerate(_random_overrides(8, seed=31)):
        modem = ['micromodem_rate0', 'modem_500', 'modem_5000'][n % 3]
        loss = ['channel.loss={model: bernoulli, p: 0.2}', GILBERT_ELLIOTT,
                'channel.loss={model: none}'][int(gen.integers(3))]
        extra = [] if n % 4 == 3 else ['channel.kind=acoustic', f'channel.modem={modem}',
                                         loss, f'channel.seed={int(gen.integers(50))}']
        if n % 2:
            extra += [CURRENT_GM, NOISE.replace('seed: 3', f'seed: {n}')]
        scenarios.append(load_scenario('formation_etc', ov + extra))
    results = run_batch(scenarios, keep_events=True, final_states=True, chunk=3)
    for sc, r in zip(scenarios, results):
        assert _compare(sc, r) == 0.0


def test_full_length_formation_etc_sea():
    # the preset at full length (400 s): acoustic link, current, mismatch and noise
    sc = load_scenario('formation_etc_sea')
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    assert _compare(sc, r) == 0.0
    assert r['communication']['channel']['delivered']['follower_1'] > 50


def test_summary_after_the_settle_time():
    # 160 s: the mean and max formation error after 150 s are there
    sc = load_scenario('formation_etc', ['duration=160', 'actuator_trigger.kind=relative'])
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    _compare(sc, r)
    assert r['formation']['follower_1']['mean_error_m_after_150s'] is not None
    assert r['vehicles']['leader']['actuator_updates']['tau_u']['count'] > 10


#: follower_1 20 m off diagonally with a fifth of the surge force: its slot asks for more
#: than the 5.6 m/s the vehicle reaches while the leader turns; follower_2's does not.
INFEASIBLE = ['vehicles.follower_1.offset=[-20,20]', 'limits.surge_force_limit=1']


@pytest.mark.parametrize('preset,overrides', [
    ('stabilize_etc', ['duration=200']),
    ('track_etc', ['duration=170', 'record_every=7']),
    ('formation', ['duration=155', 'actuator_trigger.kind=relative'] + INFEASIBLE),
    ('formation_etc_acoustic', ['duration=152'] + INFEASIBLE),
])
def test_chattering_and_slot_demand_match_the_scalar_engine(preset, overrides):
    # past the settle time (150 s): the chattering figure of every vehicle, the slot demand
    # and the warnings of every follower, exactly the scalar summary's (a decimated scalar
    # record too)
    sc = load_scenario(preset, overrides)
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    _compare(sc, r)
    for v in r['vehicles'].values():
        ch = v['chattering_after_150s']
        assert ch['window_s'] == pytest.approx(sc.duration - 150.0)
        assert ch['sign_changes_per_min'][0] == pytest.approx(
            ch['sign_changes'][0] * 60.0 / ch['window_s'])
    if sc.is_formation:
        assert [w.split(':')[0] for w in r['warnings']] == ['follower_1']
        assert r['formation']['follower_1']['slot_demand']['time_over_limits_s'] > 1.0
        assert r['formation']['follower_2']['slot_demand']['steps_over_limits'] == 0
    else:
        assert r['warnings'] == []


@pytest.mark.parametrize('preset,overrides', [
    ('track', ['dt=2', 'duration=2000']),                  # RK4 unstable at dt = 2 s
    ('formation_etc', ['dt=1.6', 'duration=3000']),        # a follower's RK4 step blows up
    ('track', ['gains.k_u=1e308', 'limits.surge_force_limit=1e308']),  # overflow at step 1
    ('formation_etc_acoustic', ['dt=1.6', 'duration=3000']),   # on the acoustic link
    ('formation_etc_sea', ['dt=2', 'duration=3000']),          # the leader, at sea
])
def test_diverged_run_is_an_error_row_at_the_scalar_step(preset, overrides):
    sc = load_scenario(preset, overrides)
    with pytest.raises(Diverged) as info:
        run_scenario(sc)
    ok = load_scenario('track', ['duration=5'])
    r, after = run_batch([sc, ok])
    assert r['error']['type'] == 'Diverged'
    assert r['diverged'] == {'vehicle': info.value.vehicle, 'step': info.value.step,
                             'time': info.value.step * sc.dt}
    assert f"vehicle {info.value.vehicle!r}" in r['error']['message']
    assert 'error' not in after and after['steps'] == 500     # the batch goes on


def test_refuses_a_field_it_does_not_model_before_running(monkeypatch):
    # every scenario field is modelled today; one the batch did not know would be refused
    # (a field it does not list must be at its default), here the channel
    monkeypatch.setattr(batch, 'SUPPORTED_FIELDS', batch.SUPPORTED_FIELDS - {'channel'})
    good = load_scenario('formation_etc', ['duration=1'])
    bad = load_scenario('formation_etc_acoustic', ['duration=1'])
    batch.check_supported(good)
    with pytest.raises(BatchUnsupported) as info:
        run_batch([good, bad])
    msg = str(info.value)
    assert isinstance(info.value, AuvEtcError)
    assert 'scenario 1' in msg and "'channel'" in msg and 'run_scenario' in msg


def test_refuses_a_trigger_kind_it_does_not_know():
    import dataclasses

    sc = load_scenario('formation_etc', ['duration=1'])
    odd = dataclasses.replace(sc, actuator_trigger=dataclasses.replace(sc.actuator_trigger,
                                                                       kind='adaptive'))
    with pytest.raises(BatchUnsupported, match="actuator_trigger.kind = 'adaptive'"):
        run_batch([odd])


def test_bad_arguments():
    with pytest.raises(AuvEtcError, match='not a Scenario'):
        run_batch(['formation_etc'])
    with pytest.raises(AuvEtcError, match='chunk'):
        run_batch([load_scenario('track', ['duration=1'])], chunk=0)
    assert run_batch([]) == []


def test_cache_stamp_covers_every_compiled_source(tmp_path, monkeypatch):
    # numba's own stamp is the hash of the loop's file only; ours must change with any
    # kernel the loop compiles in, else an edited kernel would run stale machine code
    names = {m.__name__ for m in batch._COMPILED_SOURCES}
    assert {'auv_control.kernels', 'auv_formation.kernels', 'auv_sim.model',
            'auv_sim.measurement', 'auv_sim.batch', 'auv_sim.batch_loop', 'auv_sim.sea.current',
            'auv_sim.sea.sensors', 'auv_sim.sea.channel.encoding', 'auv_sim.sea.channel.kernels'} <= names
    sim = batch.compile_batch()
    assert sim._cache._impl.locator.get_source_stamp() == batch._sources_stamp()
    fake = tmp_path / 'kernel.py'
    fake.write_text('x = 1\n')
    mod = type('M', (), {'__file__': str(fake), '__name__': 'fake'})
    monkeypatch.setattr(batch, '_COMPILED_SOURCES', batch._COMPILED_SOURCES + (mod,))
    before = batch._sources_stamp()
    fake.write_text('x = 2\n')
    assert batch._sources_stamp() != before


def test_full_length_formation_etc_with_both_triggers():
    # the run the benchmark times: 400 s, 40 000 steps, 3 vehicles
    sc = load_scenario('formation_etc', ['actuator_trigger.kind=relative'])
    r = run_batch([sc], keep_events=True, final_states=True)[0]
    assert _compare(sc, r) == 0.0
    assert r['formation']['follower_2']['mean_error_m_after_150s'] < 1.0


def test_nodes_and_scalar_engine_never_import_numba():
    # each graph node is its own process: none may pay numba's import or a JIT compile
    import subprocess
    import sys

    code = ('import sys, auv_control.controller_node, auv_formation.guidance_node, '
            'auv_formation.broadcaster_node, auv_sim.graph.plant_node, auv_sim.engine; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in ("numba", "llvmlite")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]'
