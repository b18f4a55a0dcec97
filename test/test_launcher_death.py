"""A launcher that dies leaves nothing running: real processes, real signals.

- SIGHUP (the terminal closed): the launcher, in a real pseudo-terminal whose master is
  then closed, stops the run like SIGINT, writes what it still has to say into
  ``launcher.log`` (the terminal is gone), exits 129; the bag is finalized.
- SIGKILL of the launcher (directly started nodes, and nodes behind ``ros2 run``), and
  SIGINT followed by SIGKILL during the stop: every node learns that its launcher is gone
  (parent-death signal, launcher watch: :mod:`auv_sim.graph.lifeline`) and stops; no
  process of the run is alive 10 s later; the recorder closed the bag with metadata.yaml,
  and ``auv-etc report`` of it works and says the run is incomplete.
"""
from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import graphrun  # noqa: E402
from test_launcher_faults import (make_launch, ros2_workspace,  # noqa: E402,F401
                                  wait_for_steps)

from auv_sim.bags.bag import open_bag  # noqa: E402
from auv_sim.graph.lifeline import LauncherWatch, is_ancestor  # noqa: E402

#: formation_etc's processes: recorder, 3 controllers, broadcaster, 2 guidance, plant
NODES = 8
LONG = 'duration=100'       # far from done when the launcher goes


def no_process_left(out: Path, within: float = 10.0) -> float:
    """Seconds until no process of the run folder ``out`` is alive (fails after
    ``within``)."""
    t0 = time.monotonic()
    while True:
        left = graphrun.processes_mentioning(str(out))
        if not left:
            return time.monotonic() - t0
        if time.monotonic() - t0 > within:
            cmds = {p: Path(f'/proc/{p}/cmdline').read_bytes()[:200] for p in left}
            raise AssertionError(f'{len(left)} processes of the run still alive '
                                 f'{within:g} s after the launcher died: {cmds}')
        time.sleep(0.05)


def incomplete_report(out: Path) -> dict:
    """``auv-etc report`` of the run: exit 0, a finalized bag, a note that the run is
    incomplete (the steps it holds)."""
    with open_bag(out / 'bag') as bag:
        assert bag.has_metadata and bag.complete, bag.describe()
    rep = subprocess.run([sys.executable, '-m', 'auv_sim.cli', 'report', str(out), '--json'],
                         capture_output=True, text=True, env=graphrun.env(), timeout=120)
    assert rep.returncode == 0, rep.stderr
    data = json.loads(rep.stdout)
    assert any(n.startswith('INCOMPLETE run') and f'steps 0..{data["steps"]} of 10000' in n
               for n in data['notes']), data['notes']
    return data


@pytest.mark.parametrize('how', ['direct', 'via-ros2-run', 'composed', 'discovery-server'])
def test_killed_launcher_takes_every_node_along(request, tmp_path, how):
    composed = how == 'composed'
    server = how == 'discovery-server'
    launch = make_launch(request, 'direct' if composed or server else how, tmp_path)
    out = tmp_path / 'run'
    extra = ['--composed'] if composed else ['--discovery', 'server'] if server else []
    proc = launch.start(out, LONG, extra=extra)
    try:
        wait_for_steps(out, proc, 300)
        # the launcher (--out DIR), and a process per node (behind ros2 run: a wrapper and
        # its node), or the one composed process; the discovery server names its run too
        assert len(graphrun.processes_mentioning(str(out))) == 1 + (
            1 if composed else (NODES + server) * (2 if launch.via else 1))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        no_process_left(out)
    finally:
        graphrun.kill(proc, out)
    data = incomplete_report(out)
    assert 300 <= data['steps'] < 10000
    if not composed:
        plant = (out / 'logs' / 'plant.log').read_text()
        assert f'the launcher (pid {proc.pid}) is gone: stopping' in plant


def test_sigint_then_sigkill_leaves_nothing_behind(tmp_path):
    """Ctrl-C, then SIGKILL 0.1 s later while the launcher is still stopping the run
    (every node at once; the recorder drains until 0.5 s without a message)."""
    out = tmp_path / 'run'
    proc = graphrun.start('formation_etc', out, LONG)
    try:
        wait_for_steps(out, proc, 300)
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.1)
        assert proc.poll() is None, 'the launcher was done within 0.1 s: no test'
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        no_process_left(out)
    finally:
        graphrun.kill(proc, out)
    incomplete_report(out)


def test_closed_terminal_stops_the_run_like_ctrl_c(tmp_path):
    """The launcher in a real terminal (a pseudo-terminal, its controlling one) that is
    then closed: the kernel sends SIGHUP; the run stops cleanly, exit 129, the launcher's
    last words in launcher.log, the bag finalized, nothing left."""
    out = tmp_path / 'run'
    argv = [sys.executable, '-m', 'auv_sim.cli', 'run', 'formation_etc', '--out', str(out),
            '--set', LONG]       # with its progress line: it writes to the terminal
    env = graphrun.env()
    pid, master = pty.fork()
    if pid == 0:                 # the child: session leader, the pty its terminal
        try:
            os.chdir(graphrun.REPO)
            os.execve(sys.executable, argv, env)
        finally:
            os._exit(127)
    shown = b''
    try:
        deadline = time.monotonic() + 120
        while True:
            assert time.monotonic() < deadline, shown[-2000:]
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                shown += os.read(master, 65536)
            try:
                prog = json.loads((out / 'progress.json').read_text())
            except (OSError, ValueError):
                prog = {}
            if prog.get('step', 0) >= 300 and b'x real time' in shown:
                break
        os.close(master)         # the terminal hangs up
        master = None
        deadline = time.monotonic() + 90
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            assert time.monotonic() < deadline, 'the launcher did not end after SIGHUP'
            time.sleep(0.1)
        no_process_left(out)
    finally:
        if master is not None:
            os.close(master)
        graphrun.kill(subprocess.Popen(['true']), out)
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
    assert os.waitstatus_to_exitcode(status) == 129
    log = (out / 'launcher.log').read_text()
    assert 'interrupted by signal 1 (SIGHUP)' in log and 'bag finalized' in log, log
    incomplete_report(out)


def test_launcher_watch(tmp_path):
    """The watch sees its launcher (an ancestor) go; a pid that is no ancestor counts as
    gone at once; no pid, no watch."""
    child = subprocess.Popen([sys.executable, '-c', '''
import sys, time
from auv_sim.graph.lifeline import LauncherWatch
w = LauncherWatch(int(sys.argv[1]))
print(w.gone(), flush=True)
sys.stdin.readline()
t0 = time.monotonic()
while not w.gone():
    time.sleep(0.01)
print(round(time.monotonic() - t0, 2), flush=True)
''', str(os.getpid())], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        env=graphrun.env())
    # the child's launcher is this process: alive, so not gone
    assert child.stdout.readline().strip() == 'False'
    child.stdin.close()
    child.kill()
    child.wait()
    assert is_ancestor(os.getppid()) and not is_ancestor(child.pid)
    assert LauncherWatch(child.pid).gone()         # exited, and no ancestor
    assert not LauncherWatch(None).gone()
