"""Real ROS processes for tests: project environment, own domain, logs, no orphans.

Every process started here gets ``auv_sim.graph.ros_env.ros_environment(domain_id)`` (the
localhost-only Fast DDS profile and its own ROS_DOMAIN_ID), runs in its own session
(process group) so that it and its children can be signalled together, and writes
stdout+stderr to a log file. :class:`ProcessGroup` remembers what it started and kills
whatever is left at the end (fixture ``rosprocs`` in conftest.py).

No rclpy import here: the helpers only start and watch processes.
"""
from __future__ import annotations

import os
import signal
from signal import SIGINT
import subprocess
import sys
import time
from pathlib import Path

from auv_sim.graph.ros_env import lease_domain, ros_environment

PYTHON = sys.executable
REPO = Path(__file__).resolve().parents[1]


def wait_for(predicate, timeout: float, interval: float = 0.05, what: str = 'condition'):
    """Poll ``predicate()`` until truthy (returned) or raise TimeoutError after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(interval)


class RosProcess:
    """One child process (own process group) with its log file."""

    def __init__(self, name: str, argv: list[str], *, domain_id: int, log_dir: Path,
                 env_extra: dict | None = None, cwd: Path | None = None) -> None:
        self.name = name
        self.argv = list(argv)
        self.domain_id = domain_id
        self.log_path = Path(log_dir) / f'{name}.log'
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        env = ros_environment(domain_id)
        env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
        env['PYTHONPATH'] = os.pathsep.join(
            [str(REPO)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
        if env_extra:
            env.update(env_extra)
        self.env = env
        self._log = open(self.log_path, 'wb')
        self.popen = subprocess.Popen(self.argv, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, env=env,
                                      cwd=str(cwd or REPO), start_new_session=True)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self):
        return self.popen.poll()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 30) -> str:
        return '\n'.join(self.log().splitlines()[-lines:])

    def wait_for_log(self, text: str, timeout: float) -> None:
        """Wait until ``text`` appears in the log; fail early if the process exits."""
        def seen():
            if text in self.log():
                return True
            if not self.alive():
                raise RuntimeError(f'{self.name} exited ({self.popen.returncode}) before '
                                   f'logging {text!r}:\n{self.tail()}')
            return False

        try:
            wait_for(seen, timeout, what=f'{self.name} to log {text!r}')
        except TimeoutError as err:
            raise TimeoutError(f'{err}\n--- {self.name} log ---\n{self.tail()}') from None

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the process only (not its group)."""
        if self.alive():
            os.kill(self.pid, sig)

    def wait(self, timeout: float) -> int:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired as err:
            raise TimeoutError(f'{self.name} still running after {timeout} s:\n'
                               f'{self.tail()}') from err

    def stop(self, sig: int = SIGINT, timeout: float = 15.0) -> int:
        """Signal, wait up to ``timeout``, then SIGKILL the whole group. Returns the code."""
        if self.alive():
            self.send_signal(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        self.kill_group()
        return self.popen.wait(5)

    def kill_group(self) -> None:
        """SIGKILL every process left in this process's group (its session)."""
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if self.popen.poll() is None:
            try:
                self.popen.wait(5)
            except subprocess.TimeoutExpired:
                pass
        self._log.close()


def group_members(pgid: int) -> list[int]:
    """PIDs whose process group is ``pgid`` (read from /proc)."""
    out = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(')') + 2:].split()
        # fields[0] = state, [1] = ppid, [2] = pgrp
        if len(fields) > 2 and int(fields[2]) == pgid and fields[0] != 'Z':
            out.append(int(entry.name))
    return out


class ProcessGroup:
    """The processes of one test: start, find, and clean up (no orphans)."""

    def __init__(self, log_dir: Path, domain_id: int | None = None) -> None:
        self.log_dir = Path(log_dir)
        self._lease = None
        if domain_id is None:
            self._lease = lease_domain()
            domain_id = self._lease.domain_id
        self.domain_id = domain_id
        self.procs: list[RosProcess] = []

    def start(self, name: str, argv: list[str], **kwargs) -> RosProcess:
        kwargs.setdefault('domain_id', self.domain_id)
        proc = RosProcess(name, argv, log_dir=self.log_dir, **kwargs)
        self.procs.append(proc)
        return proc

    def python(self, name: str, module_or_script: str, *args: str, **kwargs) -> RosProcess:
        """Start ``python -m module`` (dotted name) or ``python script.py`` with args."""
        if module_or_script.endswith('.py'):
            argv = [PYTHON, module_or_script, *args]
        else:
            argv = [PYTHON, '-m', module_or_script, *args]
        return self.start(name, argv, **kwargs)

    def cleanup(self) -> list[int]:
        """Kill every group still alive; return the PIDs that had to be killed."""
        leftovers = []
        for proc in self.procs:
            members = group_members(proc.pid)
            leftovers += members
            proc.kill_group()
        if self._lease is not None:
            self._lease.release()
            self._lease = None
        return leftovers

    def orphans(self) -> list[int]:
        """PIDs still alive in any started process group."""
        return [pid for proc in self.procs for pid in group_members(proc.pid)]
