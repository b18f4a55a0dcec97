"""Time from header stamps (auv_control.sample_clock): jittered and dropped stamps, by hand.

Every expected t and dt below is worked out from the stamps by hand: a stamp of
1_019_500_000 ns with time zero at 1 s is t = 0.0195 s. The float literals are the correctly
rounded decimals, which the clock's one exact division must give to the last bit.
"""
import re
from fractions import Fraction
from datetime import datetime, timezone

import numpy as np
import pytest

from auv_control.sample_clock import (Sample, SampleClock, SampleClockError, stamp_ns)
from auv_sim.validation import AuvEtcError

S = 1_000_000_000          # ns per s
MS = 1_000_000             # ns per ms


def accept_all(clock, stamps):
    return [clock.accept(s) for s in stamps]


def test_jittered_stamps_give_their_t_and_dt():
    clock = SampleClock(0.01)
    # 1 s, then steps of 10, 9.5, 10.7, 9.8 and 20 ms (a lost message)
    stamps = [1 * S, 1 * S + 10 * MS, 1 * S + 19_500_000, 1 * S + 30_200_000,
              1 * S + 40 * MS, 1 * S + 60 * MS]
    got = accept_all(clock, stamps)
    assert [s.k for s in got] == [0, 1, 2, 3, 4, 5]
    assert [s.t for s in got] == [0.0, 0.01, 0.0195, 0.0302, 0.04, 0.06]
    assert [s.dt for s in got] == [0.01, 0.01, 0.0095, 0.0107, 0.0098, 0.02]
    assert [s.t_ns for s in got] == [0, 10 * MS, 19_500_000, 30_200_000, 40 * MS, 60 * MS]
    assert [s.stamp_ns for s in got] == stamps
    # late: dt > 1.5 * 10 ms = 15 ms; only the 20 ms step
    assert [s.late for s in got] == [False, False, False, False, False, True]
    assert clock.stats() == {'accepted': 6, 'dropped_repeated': 0, 'dropped_backwards': 0,
                             'dropped_early': 0, 'late': 1, 'late_factor': 1.5,
                             'nominal_dt': 0.01, 'dt_min': 0.0095, 'dt_max': 0.02,
                             'dt_mean': 0.012}          # 60 ms over 5 steps
    assert clock.time_zero_ns == 1 * S


def test_repeated_and_backwards_stamps_are_dropped_and_counted():
    clock = SampleClock(0.01)
    got = accept_all(clock, [0, 10 * MS, 10 * MS, 5 * MS, 25 * MS, 25 * MS, 24 * MS,
                             35 * MS])
    assert got[2] is None and got[3] is None and got[5] is None and got[6] is None
    kept = [s for s in got if s is not None]
    assert [s.k for s in kept] == [0, 1, 2, 3]
    assert [s.t for s in kept] == [0.0, 0.01, 0.025, 0.035]
    # the step after the drops is measured from the last accepted stamp (10 ms), not from
    # the dropped 5 ms one: 15 ms, which is not late (not above 1.5 * 10 ms)
    assert [s.dt for s in kept] == [0.01, 0.01, 0.015, 0.01]
    assert not kept[2].late
    assert (clock.dropped_repeated, clock.dropped_backwards, clock.dropped_early) == (2, 2, 0)
    assert clock.dropped == 4
    assert clock.accepted == 4
    assert (clock.dt_min, clock.dt_max) == (0.01, 0.015)
    assert clock.dt_mean == float(Fraction(7, 600))     # 35 ms over 3 steps
    assert clock.last_stamp_ns == 35 * MS


def test_a_stamp_repeating_the_first_is_dropped():
    clock = SampleClock(0.01)
    assert clock.accept(7 * S).t == 0.0
    assert clock.accept(7 * S) is None
    assert clock.dropped_repeated == 1
    assert clock.accept(7 * S + 10 * MS).dt == 0.01


@pytest.mark.parametrize('dt_ns, late', [(15 * MS, False), (15 * MS + 1, True),
                                         (15 * MS - 1, False), (40 * MS, True)])
def test_late_is_strictly_above_the_factor_times_nominal(dt_ns, late):
    clock = SampleClock(0.01)
    clock.accept(0)
    assert clock.accept(dt_ns).late is late
    assert clock.late == int(late)


def test_late_factor_and_nominal_dt_given():
    # nominal 20 ms, factor 2: late above 40 ms; first_dt is still the first sample's dt
    clock = SampleClock(0.01, nominal_dt=0.02, late_factor=2.0)
    got = accept_all(clock, [0, 40 * MS, 80 * MS + 1])
    assert [s.dt for s in got] == [0.01, 0.04, 0.040000001]
    assert [s.late for s in got] == [False, False, True]
    assert clock.late_threshold_ns == 40 * MS


@pytest.mark.parametrize('first, t, t_next', [(5 * S, 0.0, 0.02),
                                              (5 * S + 500 * MS, 0.5, 0.52)])
def test_time_zero_given(first, t, t_next):
    clock = SampleClock(0.01, time_zero=5 * S)
    # before time zero: dropped as early, however many
    assert clock.accept(4 * S + 990 * MS) is None
    assert clock.accept(0) is None
    assert clock.dropped_early == 2
    s0 = clock.accept(first)
    assert (s0.k, s0.t, s0.dt, s0.t_ns) == (0, t, 0.01, first - 5 * S)
    s1 = clock.accept(first + 20 * MS)
    assert (s1.k, s1.t, s1.dt) == (1, t_next, 0.02)
    # once a sample is taken, an earlier stamp is backwards, not early
    assert clock.accept(4 * S) is None
    assert (clock.dropped_early, clock.dropped_backwards) == (2, 1)


def test_time_zero_after_the_first_stamp_is_not_reset_by_it():
    clock = SampleClock(0.01, time_zero=0)
    s = clock.accept(3 * S)
    assert (s.t, s.t_ns) == (3.0, 3 * S)


def test_one_nanosecond_steps_across_a_second_boundary():
    clock = SampleClock(0.01)
    pairs = [(41, 999_999_998), (41, 999_999_999), (42, 0), (42, 0), (42, 1)]
    got = [clock.accept_stamp(sec, nsec) for sec, nsec in pairs]
    assert got[3] is None and clock.dropped_repeated == 1
    kept = [s for s in got if s is not None]
    assert [s.stamp_ns for s in kept] == [41_999_999_998, 41_999_999_999, 42_000_000_000,
                                          42_000_000_001]
    assert [s.t_ns for s in kept] == [0, 1, 2, 3]
    assert [s.dt for s in kept] == [0.01, 1e-9, 1e-9, 1e-9]
    assert [s.t for s in kept] == [0.0, 1e-9, 2e-9, 3e-9]
    assert stamp_ns(41, 999_999_999) + 1 == stamp_ns(42, 0)
    # sec wins over nanosec: (42, 0) after (41, 999_999_999) is later, (41, ...) after
    # (42, 1) is backwards
    assert clock.accept_stamp(41, 999_999_999) is None
    assert clock.dropped_backwards == 1


def test_wall_clock_stamps_keep_one_nanosecond():
    base = int(datetime(2026, 6, 1, tzinfo=timezone.utc).timestamp()) * S
    assert base == 1_780_272_000 * S
    # the premise: as a float, a 2026 stamp cannot tell 1 ns apart (spacing 256 ns)
    assert float(base) == float(base + 1)
    clock = SampleClock(0.01)
    got = accept_all(clock, [base, base + 1, base + 1, base + 2, base + 10 * MS + 2])
    assert got[2] is None and clock.dropped_repeated == 1
    kept = [s for s in got if s is not None]
    assert [s.t_ns for s in kept] == [0, 1, 2, 10 * MS + 2]
    assert [s.dt for s in kept] == [0.01, 1e-9, 1e-9, 0.01]
    assert kept[-1].t == 0.010000002
    assert (clock.dt_min_ns, clock.dt_max_ns) == (1, 10 * MS)
    assert clock.dt_mean == float(Fraction(10_000_002, 3 * S))


def test_wall_clock_grid_gives_the_scenario_dt_to_the_last_bit():
    # stamps round(dt * 1e9) ns apart, as the lockstep nodes stamp k * dt_ns: every dt is
    # the scenario's 0.01 itself and t_k is k / 100, however large the stamps
    base = 1_780_272_000 * S + 123_456_789
    clock = SampleClock(0.01)
    for k in range(2001):
        s = clock.accept(base + k * 10 * MS)
        assert s.dt == 0.01 and s.t == k / 100 and not s.late
    assert (clock.dt_min, clock.dt_max, clock.dt_mean, clock.late) == (0.01, 0.01, 0.01, 0)


def test_stats_before_a_step_is_measured():
    clock = SampleClock(0.05)
    assert clock.stats()['dt_mean'] is None
    assert clock.accept(S).dt == 0.05
    st = clock.stats()
    assert (st['accepted'], st['dt_min'], st['dt_max'], st['dt_mean']) == (1, None, None,
                                                                          None)
    assert clock.intervals == 0


def test_numpy_integer_stamps_are_ints():
    clock = SampleClock(0.01)
    s = clock.accept(np.int64(3 * S))
    assert s.stamp_ns == 3 * S and type(s.stamp_ns) is int
    assert clock.accept(np.uint32(0)) is None and clock.dropped_backwards == 1
    assert stamp_ns(np.int32(2), np.uint32(5)) == 2 * S + 5


def test_sample_is_a_named_tuple():
    s = SampleClock(0.01).accept(S)
    assert s == Sample(0, 0.0, 0.01, S, 0, False)
    assert s._fields == ('k', 't', 'dt', 'stamp_ns', 't_ns', 'late')


@pytest.mark.parametrize('stamp, words', [
    (-1, 'stamp must be >= 0'),
    (2 ** 63, 'stamp must be >= 0 and <= 2**63 - 1'),
    (1.5, 'stamp must be an int of nanoseconds'),
    (1e18, 'stamp must be an int of nanoseconds'),
    (True, 'stamp must be an int of nanoseconds'),
    ('5', 'stamp must be an int of nanoseconds'),
    (None, 'stamp must be an int of nanoseconds'),
])
def test_bad_stamp_raises_naming_the_value_and_changes_nothing(stamp, words):
    clock = SampleClock(0.01)
    clock.accept(S)
    with pytest.raises(SampleClockError, match=re.escape(words) + '.*' +
                       re.escape(repr(stamp))):
        clock.accept(stamp)
    assert clock.accepted == 1 and clock.dropped == 0 and clock.last_stamp_ns == S


@pytest.mark.parametrize('sec, nanosec, words, value', [
    (-1, 0, 'stamp sec must be >= 0', -1),
    (0, 1_000_000_000, 'stamp nanosec must be in [0, 999999999]', 1_000_000_000),
    (0, -1, 'stamp nanosec must be in [0, 999999999]', -1),
    (1.0, 0, 'stamp sec must be an int', 1.0),
    (0, 0.5, 'stamp nanosec must be an int', 0.5),
    (False, 0, 'stamp sec must be an int', False),
])
def test_bad_sec_nanosec_raises_naming_the_value(sec, nanosec, words, value):
    with pytest.raises(SampleClockError, match=re.escape(words) + '.*' +
                       re.escape(repr(value))):
        stamp_ns(sec, nanosec)
    with pytest.raises(SampleClockError):
        SampleClock(0.01).accept_stamp(sec, nanosec)


@pytest.mark.parametrize('kwargs, words, value', [
    ({'first_dt': 0.0}, 'first_dt must be finite and > 0 s', 0.0),
    ({'first_dt': -0.01}, 'first_dt must be finite and > 0 s', -0.01),
    ({'first_dt': float('nan')}, 'first_dt must be finite and > 0 s', float('nan')),
    ({'first_dt': float('inf')}, 'first_dt must be finite and > 0 s', float('inf')),
    ({'first_dt': 'fast'}, 'first_dt must be a number of seconds', 'fast'),
    ({'first_dt': True}, 'first_dt must be a number of seconds', True),
    ({'first_dt': 0.01, 'nominal_dt': -1.0}, 'nominal_dt must be finite and > 0', -1.0),
    ({'first_dt': 0.01, 'nominal_dt': 1e-10}, 'nominal_dt must be at least 1 ns', 1e-10),
    ({'first_dt': 0.01, 'late_factor': 0.5}, 'late_factor must be finite and >= 1', 0.5),
    ({'first_dt': 0.01, 'late_factor': float('inf')}, 'late_factor must be finite',
     float('inf')),
    ({'first_dt': 0.01, 'late_factor': None}, 'late_factor must be a number', None),
    ({'first_dt': 0.01, 'time_zero': -5}, 'time_zero must be >= 0', -5),
    ({'first_dt': 0.01, 'time_zero': 5.0}, 'time_zero must be an int of nanoseconds', 5.0),
])
def test_bad_settings_raise_naming_the_value(kwargs, words, value):
    with pytest.raises(SampleClockError, match=re.escape(words) + '.*' +
                       re.escape(repr(value))) as info:
        SampleClock(**kwargs)
    assert isinstance(info.value, AuvEtcError) and not isinstance(info.value, AssertionError)
