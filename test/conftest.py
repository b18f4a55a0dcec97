"""Shared fixtures. ROS process helpers live in test/rosproc.py (no rclpy import)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rosproc import ProcessGroup  # noqa: E402

from auv_sim.graph.ros_env import remove_dead_shm_segments  # noqa: E402


@pytest.fixture(autouse=True)
def _dead_shm_segments_removed():
    """Tests kill DDS processes on purpose; each leaves a 4 MiB segment in /dev/shm
    (RAM) that nothing would ever free: the suite removes them as it goes."""
    yield
    remove_dead_shm_segments()


@pytest.fixture
def rosprocs(tmp_path):
    """A :class:`rosproc.ProcessGroup` on its own leased ROS_DOMAIN_ID; logs under
    ``tmp_path/logs``. At teardown every process group still alive is killed and the
    test fails if a started process had left children behind after it exited."""
    group = ProcessGroup(tmp_path / 'logs')
    yield group
    exited = [p for p in group.procs if not p.alive()]
    stray = [pid for p in exited for pid in __import__('rosproc').group_members(p.pid)]
    group.cleanup()
    assert not stray, f'orphan processes left by exited test processes: {stray}'
