"""``auv-etc run --free`` with the acoustic channel: the ``acoustic_channel`` node in free
mode between the broadcaster and the followers, against the engine's link.

formation_etc_acoustic (a WHOI Micro-Modem at 80 bps: a 32-byte frame is 3.2 s on air,
10 % of the packets lost per follower) free-running at 2x for 60 s, every node a process
of its own on a leased ROS_DOMAIN_ID. Checked: the channel's counts against the engine's
(the free broadcaster offers a few more, a command acting from its arrival); every
delivery in the bag is one the channel counted and the follower's guidance received;
each carries the time tag of a broadcast that was sent, and reached the follower no
sooner than the frame's air time after it; the slots are held as in the engine.
"""
from __future__ import annotations

import pytest

import graphrun
from auv_sim.bags.bag import open_bag

DURATION, RATE = 60, 2.0
SCENARIO = 'formation_etc_acoustic'
#: 32 bytes at 80 bps (the micromodem_rate0 preset): the least a delivery can take after
#: its sample, s (its range over the speed of sound comes on top).
AIR_TIME = 32 * 8 / 80


@pytest.fixture(scope='module')
def acoustic_run(tmp_path_factory):
    from auv_sim.engine.run import run_scenario
    from auv_sim.results.summary import summarize
    from auv_sim.scenario import load_scenario

    out = tmp_path_factory.mktemp('free_acoustic') / 'run'
    summary = graphrun.run(SCENARIO, out, f'duration={DURATION}',
                           extra=['--free', '--rate', str(RATE)], timeout=600)
    engine = summarize(run_scenario(load_scenario(SCENARIO, [f'duration={DURATION}'])))
    return out, summary, engine


def test_the_channel_counts_as_the_engine(acoustic_run):
    _, got, engine = acoustic_run
    assert got['graph']['mode'] == 'free'
    have, want = got['communication']['channel'], engine['communication']['channel']
    assert have['kind'] == 'acoustic'
    assert abs(have['offered'] - want['offered']) <= 0.15 * want['offered'], (have, want)
    assert abs(have['sent'] - want['sent']) <= 2, (have['sent'], want['sent'])
    for f, n in want['delivered'].items():
        assert abs(have['delivered'][f] - n) <= 2, (f, have['delivered'], want['delivered'])
        assert have['in_flight'][f] in (0, 1)
    # the slots are held as in the engine (at 60 s the last broadcasts' timing, which
    # differs, still moves the final error by some centimetres either way)
    for f, slot in engine['formation'].items():
        assert slot['final_error_m'] < 0.2
        assert got['formation'][f]['final_error_m'] < 0.2, (f, got['formation'][f])


def test_every_delivery_is_a_sent_frame_after_its_air_time(acoustic_run):
    from auv_sim.scenario import load_scenario
    from auv_sim.sea.channel.encoding import dccl_index, dccl_value

    out, got, _ = acoustic_run
    counts = got['communication']['channel']['delivered']
    u = load_scenario(SCENARIO).channel.encoding.u
    with open_bag(out / 'bag') as bag:
        twist = bag.decoder('/formation/leader_velocity')
        sent = {}
        for _, _, data in bag.messages('/formation/leader_velocity'):
            m = twist(data)
            sent[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m.twist.linear.x
        for f, n in counts.items():
            topic = f'/{f}/acoustic/leader_velocity'
            delivered = [(t, twist(data)) for _, t, data in bag.messages(topic)]
            assert len(delivered) == n, (f, len(delivered), n)
            for log_time, m in delivered:
                stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                assert stamp in sent, (f, stamp)
                # the frame's encoding clamps the velocity to its field and quantises it
                # (a leader reversing at start-up goes below u's -3 m/s)
                want = dccl_value(dccl_index(sent[stamp], u.min, u.max, u.resolution),
                                  u.min, u.resolution)
                assert m.twist.linear.x == pytest.approx(want, abs=1e-9), (f, stamp)
                assert (log_time - stamp) * 1e-9 >= AIR_TIME - 1e-6, (f, log_time, stamp)
            # the guidance's last status: every delivery received ('received', first field
            # after step)
            last, status = None, bag.decoder(f'/sim/{f}_guidance/status')
            for _, _, data in bag.messages(f'/sim/{f}_guidance/status'):
                last = status(data)
            assert last.position[1] == n, (f, last.position[:2], n)
