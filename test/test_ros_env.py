"""auv_sim.graph.ros_env: the scheduling policies a node's process can take (real threads);
the shared-memory segments of dead DDS processes removed (real participants)."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap

import pytest

from auv_sim.graph.ros_env import (SCHEDULING_POLICIES, SHM_DIR, remove_dead_shm_segments,
                                   set_process_scheduling)

pytestmark = pytest.mark.skipif(not hasattr(os, 'SCHED_BATCH'), reason='Linux policies')


@pytest.mark.parametrize('kind,policy', [('batch', 'SCHED_BATCH'), ('idle', 'SCHED_IDLE'),
                                         ('normal', 'SCHED_OTHER')])
def test_every_thread_and_later_ones_take_the_policy(kind, policy):
    # in a child: the policy of this process cannot be undone without privileges
    code = textwrap.dedent(f'''
        import os, threading
        from auv_sim.graph.ros_env import set_process_scheduling
        gate = threading.Event()
        early = threading.Thread(target=gate.wait)
        early.start()
        assert set_process_scheduling({kind!r}) == []
        late = threading.Thread(target=gate.wait)
        late.start()
        tasks = os.listdir('/proc/self/task')
        policies = {{os.sched_getscheduler(int(t)) for t in tasks}}
        gate.set()      # counted before: the threads may end as soon as the gate opens
        print(sorted(policies) == [os.{policy}], len(tasks))
    ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[0] == 'True'
    assert int(out[1]) >= 3      # main, early and late threads were all checked


def test_unknown_policy_is_refused():
    with pytest.raises(ValueError, match="'fifo'"):
        set_process_scheduling('fifo')
    assert SCHEDULING_POLICIES == ('normal', 'batch', 'idle')


_SEGMENT = re.compile(r'fastrtps_[0-9a-z]{16}')


def _segments() -> set[str]:
    return {name for name in os.listdir(SHM_DIR) if _SEGMENT.fullmatch(name)}


def _participant(rosprocs, name: str):
    proc = rosprocs.python(name, 'test/ros_publisher.py', '--count', '0', '--wait-subs', '0',
                           '--linger', '60')
    proc.wait_for_log('publishers matched', 30)
    return proc


@pytest.mark.skipif(not SHM_DIR.is_dir(), reason='no /dev/shm')
def test_dead_participants_segments_are_removed_live_ones_kept(rosprocs):
    """Real Fast DDS participants: one killed with SIGKILL leaves its segments in RAM (Fast
    DDS never frees them); they are removed, once old enough, and a live one's are kept."""
    before = _segments()
    live = _participant(rosprocs, 'live')
    live_segments = _segments() - before
    doomed = _participant(rosprocs, 'doomed')
    doomed_segments = _segments() - before - live_segments
    assert live_segments and doomed_segments
    doomed.send_signal(signal.SIGKILL)
    doomed.wait(10)
    assert doomed_segments <= _segments()                 # what Fast DDS leaves behind
    assert remove_dead_shm_segments(min_age=600.0) == (0, 0)   # too young to be touched
    assert doomed_segments <= _segments()
    removed, freed = remove_dead_shm_segments(min_age=0.0)
    assert removed >= len(doomed_segments) and freed >= 4 * 2**20 * len(doomed_segments)
    left = _segments()
    assert not doomed_segments & left
    assert live_segments <= left and live.alive()
    for name in live_segments:                            # and their lock files
        assert (SHM_DIR / f'{name}_el').exists()
