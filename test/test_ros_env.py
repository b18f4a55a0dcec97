"""auv_sim.graph.ros_env: the scheduling policies a node's process can take (real threads)."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from auv_sim.graph.ros_env import SCHEDULING_POLICIES, set_process_scheduling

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
