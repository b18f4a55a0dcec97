"""``auv-etc run``: a scenario as a ROS 2 graph of separate processes, recorded to a bag.

    auv-etc run SCENARIO [--set k=v ...] [--out DIR] [--json] [--plots DIR]
                [--domain-id N] [--composed] [--via-ros2-run] [--cpu-placement auto|none]
                [--exclude-topics REGEX] [--stall-timeout S] [--quiet] [--free [--rate R]]

1. The scenario is loaded and validated first: bad input is reported (exit 2) before any
   process starts.
2. A ROS_DOMAIN_ID is leased (``--domain-id`` pins one so that other tools can watch), and
   every child gets :func:`auv_sim.graph.ros_env.ros_environment` (localhost-only Fast DDS).
3. One ``<node>.params.yaml`` per node is written into ``DIR/params``
   (:mod:`auv_sim.graph.ros_params`); every node is started as its own process, the very
   executable ``ros2 run auv_etc <name>`` starts, with
   ``--ros-args -r __node:=<name> --params-file <file>``: console scripts next to
   ``sys.executable`` (venv), else ``<prefix>/lib/auv_etc`` of a colcon install, or
   through ``ros2 run`` (``--via-ros2-run``). ``--composed`` runs every node in one process
   on one executor instead (:mod:`auv_sim.graph.composed`); with ``--free``, the plant and
   the recorder in processes of their own and every other node in one. Each process writes its log to
   ``DIR/logs/<node>.log`` and runs in its own process group, which every signal goes to
   (so that it reaches the node behind ``ros2 run``, a child of the ``ros2`` process).
   With ``--cpu-placement auto`` (default) each node process is pinned to a CPU by lane
   (:func:`~auv_sim.graph.processes.cpu_placement`), from its start on (the node behind a
   wrapper included). How each process is found, placed, started, signalled and waited
   for: :mod:`auv_sim.graph.processes`.
4. The plant starts step 0 once every publisher and subscription matched; the launcher
   shows progress (simulated time, real-time factor) on stderr.
5. End: the plant exits after step N. The launcher then stops the computing nodes (each
   first waits until the recorder has acknowledged every message it sent), then the
   recorder (it drains and closes the bag).
   ``--free``: the graph free-running instead of in lockstep (every node ``mode: free``,
   :func:`auv_sim.graph.launch_plan.free_parameters`): the plant integrates on its own
   clock, ``--rate`` R times real time, publishing ``/clock``, and applies each command as
   it arrives; each node acts on each message it receives; the recorder logs receive
   time. The plant ends the run after step N as in lockstep.
6. The summary is computed from the bag (:func:`auv_sim.bags.bag_record.record_from_bag`), the
   same keys as ``auv-etc sim``, plus the bag's path and size and the leader-velocity
   message counts as published, as received by each follower and as found in the bag.

Faults: a node that exits during the run (or a stall) stops the run within about a
second: every node is stopped at once, the recorder draining what is in flight and
finalizing the bag with what it has; exit 1 naming the node, with the tail of its log. SIGINT/SIGTERM: the same, exit
130. SIGHUP (the terminal closed, an ssh connection dropped): the same, exit 129, and
what the launcher still has to say goes to ``DIR/launcher.log`` instead of the terminal
that is gone. No process is left behind (each group is SIGKILLed at the end).

A launcher that dies without stopping its nodes (SIGKILL, the OOM killer) takes them
along: each node gets SIGHUP when its parent dies and watches the launcher's pid
(:mod:`auv_sim.graph.lifeline`); it stops as on SIGINT, the recorder closes the bag with
what it has (metadata.yaml included), and ``auv-etc report`` says which steps it holds.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import sys
import time
from pathlib import Path

from auv_sim.graph import lifeline
# the run's bounds, shared with the launch file: part of this module's API too
from auv_sim.graph.launch_plan import (RECORDER_MAX_LAG, RECORDER_QUEUE_DEPTH,
                                       RECORDER_STOP_TIMEOUT, STOP_TIMEOUT, free_problem)
from auv_sim.graph.run_signals import RunSignals
# the processes of a run: part of this module's API too
from auv_sim.graph.processes import Child, LaunchError, cpu_placement, executable
from auv_sim.graph.ros_env import (DISCOVERY_SERVER, DISCOVERY_SERVER_ABOVE, discovery_for,
                                   node_role, run_participants)
from auv_sim.validation import AuvEtcError, ScenarioError

__all__ = ['EXIT_FAIL', 'EXIT_HANGUP', 'EXIT_INTERRUPTED', 'EXIT_OK', 'EXIT_USAGE', 'HANGUP_LOG',
           'PROG', 'RECORDER_MAX_LAG', 'RECORDER_QUEUE_DEPTH', 'RECORDER_STOP_TIMEOUT',
           'STALL_TIMEOUT', 'STARTUP_TIMEOUT', 'STOP_TIMEOUT', 'Child', 'GraphRun', 'LaunchError',
           'check_exclude', 'cpu_placement', 'executable', 'main', 'summary_topics']

PROG = 'auv-etc run'
EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_HANGUP = 0, 1, 2, 130, 129
#: Where the launcher's output goes once its terminal has hung up (in the run folder).
HANGUP_LOG = 'launcher.log'

STARTUP_TIMEOUT = 120.0   #: s until step 0, for up to :data:`STARTUP_PROCESSES` processes
#: Above this many processes the start-up time allowed grows with their square: SIMPLE
#: discovery has every participant tell every other of each of its endpoints, and the
#: processes import rclpy and discover each other on the same 2 CPUs.
STARTUP_PROCESSES = 32


def startup_timeout(processes: int) -> float:
    """Seconds until step 0 a run of ``processes`` DDS participants is given:
    :data:`STARTUP_TIMEOUT`, times (processes / :data:`STARTUP_PROCESSES`)^2 above that
    many (a 50-follower run's 104 processes: 1268 s)."""
    return STARTUP_TIMEOUT * max(1.0, processes / STARTUP_PROCESSES) ** 2
STALL_TIMEOUT = 60.0      # s without a new step
#: Processes of a free composed run (--free --composed): the plant, the recorder, the rest.
FREE_COMPOSED_PROCESSES = 3


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description='Run a scenario as a ROS 2 graph '
                                '(one process per node) and record every topic to a bag.')
    p.add_argument('scenario', metavar='SCENARIO')
    p.add_argument('--set', dest='overrides', action='append', default=[],
                   metavar='KEY=VALUE', help='override a scenario field (repeatable)')
    p.add_argument('--out', metavar='DIR', help='run folder (default runs/<scenario>-<time>)')
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--domain-id', type=int, default=None, metavar='N',
                   help='ROS_DOMAIN_ID to use (default: a free one, leased)')
    p.add_argument('--composed', action='store_true',
                   help='all nodes in one process on one executor (with --free: the '
                        'plant and the recorder in processes of their own, the rest in '
                        'one)')
    p.add_argument('--via-ros2-run', action='store_true',
                   help='start the nodes through "ros2 run auv_etc <node>"')
    p.add_argument('--cpu-placement', choices=('auto', 'none'), default='auto',
                   help='auto (default): pin each node process to a CPU by lane (the '
                        "plant's, one per follower); none: leave placement to the OS")
    p.add_argument('--exclude-topics', '--exclude-regex', dest='exclude_topics',
                   metavar='REGEX', default='',
                   help='do not record the topics whose name REGEX matches anywhere (Python '
                        're.search; "ros2 bag record --exclude-regex" applies std::regex_search '
                        'to topic and service names alike, and this graph has no services). '
                        'Works on top of the full topic list, as --exclude-regex does on top '
                        'of --all. Topics the summary needs (odometry, thruster commands, '
                        'leader velocity, /sim/*/status) cannot be excluded (exit 2); e.g. '
                        "'/sonar/|/reference$|^/clock$'")
    p.add_argument('--discovery', choices=('auto', 'simple', 'server'), default='auto',
                   help='simple (SIMPLE discovery), server (a discovery server node, '
                        'every other node its client) or auto (default): server above '
                        f'{DISCOVERY_SERVER_ABOVE} processes')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    p.add_argument('--free', action='store_true',
                   help='free-running: the plant on its own clock, every node acting on '
                        'each message it receives (default: lockstep, the graph equal to '
                        'the engine bit for bit)')
    p.add_argument('--rate', type=float, default=None, metavar='R',
                   help='--free: the plant runs at R times real time, publishing /clock '
                        '(default 1)')
    p.add_argument('--stall-timeout', type=float, default=STALL_TIMEOUT, metavar='S',
                   help=f'end the run (exit 1) after S s without a new step (default '
                        f'{STALL_TIMEOUT:g}); never while a node of the run is stopped '
                        '(SIGSTOP, Ctrl-Z, a debugger): the run waits for it')
    return p


def summary_topics(scenario) -> list[str]:
    """Topics :func:`auv_sim.bags.bag_record.record_from_bag` reads (odometry, thruster commands
    as events, the leader velocity, every ``/sim/*/status``, which are also the recorder's
    progress topics)."""
    from auv_sim import graph_plan
    from auv_sim.bags.bag_record import record_decoders

    read = record_decoders(scenario)
    return [t for t in graph_plan.topic_plan(scenario, recording=True)
            if t in read or t.startswith('/sim/')]


def check_exclude(scenario, regex: str) -> str:
    """The excluded topics' regex, checked: it compiles and spares :func:`summary_topics`.

    Raises
    ------
    LaunchError
        Naming the needed topics it would exclude.
    """
    try:
        rx = re.compile(regex)
    except re.error as err:
        raise LaunchError(f'--exclude-topics {regex!r}: not a regular expression: {err}'
                          ) from err
    needed = [t for t in summary_topics(scenario) if rx.search(t)]
    if needed:
        raise LaunchError(f'--exclude-topics {regex!r} would exclude topics the summary needs: '
                          f'{", ".join(needed)}')
    return regex


def _read_progress(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


# -- the run ------------------------------------------------------------------------------
class GraphRun:
    """Start, watch and stop the processes of one run (:meth:`GraphRun.watch`: the exit code)."""

    def __init__(self, scenario, run_dir: Path, domain_id: int, composed: bool = False,
                 via_ros2_run: bool = False, progress: bool = True,
                 cpu_placement_mode: str = 'auto', exclude_topics: str = '',
                 stall_timeout: float = STALL_TIMEOUT, discovery: str = 'auto',
                 free: bool = False, rate: float = 1.0) -> None:
        from auv_sim.graph import ros_params
        from auv_sim import graph_plan

        self.scenario = scenario
        self.free = free
        self.rate = rate
        self.stall_timeout = stall_timeout
        self.startup_timeout = None     # set by start(): startup_timeout(processes)
        self.run_dir = Path(run_dir).resolve()  # nodes run with cwd = run_dir
        self.domain_id = domain_id
        self.composed = composed
        self.via_ros2_run = via_ros2_run
        self.show_progress = progress
        self.bag_dir = self.run_dir / 'bag'
        self.log_dir = self.run_dir / 'logs'
        self.progress_file = self.run_dir / 'progress.json'
        self.nodes = graph_plan.graph_nodes(scenario, recording=True)
        # composed: one process (free: the plant, the recorder and the rest), nothing
        # much to discover
        self.discovery = ('simple' if composed else
                          discovery_for(len(self.nodes), discovery))
        self.placement = {}
        if cpu_placement_mode == 'auto' and not composed and hasattr(os, 'sched_getaffinity'):
            self.placement = cpu_placement(self.nodes, os.sched_getaffinity(0))
        # the same parameters as the launch file's (auv_sim.graph.launch_plan): recorder lag
        # bound, deep recorder queue, scheduling, the scenario for the bag's metadata
        from auv_sim.graph.launch_plan import graph_parameters

        extra = graph_parameters(scenario, bag_dir=self.bag_dir,
                                 progress_file=self.progress_file, composed=composed,
                                 free=free, rate=rate)
        if exclude_topics:
            # the recorder leaves them out and their publishers do not wait for it there
            for node in self.nodes:
                key = 'exclude_regex' if node.role == 'recorder' else 'recorder_exclude_regex'
                extra.setdefault(node.name, {})[key] = exclude_topics
        self.params = ros_params.write_params_files(scenario, self.run_dir / 'params',
                                                    recording=True, extra=extra)
        from auv_sim.bags.bag_record import SCENARIO_FILE
        from auv_sim.scenario import scenario_to_dict

        (self.run_dir / SCENARIO_FILE).write_text(
            json.dumps(scenario_to_dict(scenario), indent=1, sort_keys=True))
        self.children: list[Child] = []
        self.failure = ''
        self.timing: dict = {}

    def _env(self, role: str = 'simple') -> dict:
        from auv_sim.graph.ros_env import ros_environment

        env = ros_environment(self.domain_id,   # composed: a participant per process
                              participants=self.participants,
                              profile_dir=self.run_dir, role=role)
        env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
        # every node watches this process: it stops when the launcher is gone
        env[lifeline.LAUNCHER_PID_ENV] = str(os.getpid())
        return env

    @property
    def participants(self) -> int:
        """DDS participants of the run: a process per node (composed: one; free and
        composed: the plant, the recorder and the rest), and the discovery server."""
        if self.composed:
            return FREE_COMPOSED_PROCESSES if self.free else 1
        return run_participants(len(self.nodes), self.discovery)

    def start(self) -> None:
        self.startup_timeout = startup_timeout(self.participants)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if self.discovery == 'server':      # first: the clients find it as they come up
            argv = executable(DISCOVERY_SERVER, self.via_ros2_run) + [   # names its run
                '--ros-args', '-r', f'__node:={DISCOVERY_SERVER}', '-p', 'linger:=0.0',
                '-p', f'run:={self.run_dir}']
            self.children.append(Child(DISCOVERY_SERVER, argv, self._env('server'),
                                       self.log_dir / f'{DISCOVERY_SERVER}.log',
                                       self.run_dir, via_ros2_run=self.via_ros2_run))
        env = self._env(node_role(self.discovery))
        own = self.nodes
        if self.composed:
            # free: the plant keeps real time in a process of its own, and the recorder,
            # which takes every message, takes them in its own
            own = [n for n in self.nodes if self.free and n.role in ('recorder', 'plant')]
            argv = [sys.executable, '-m', 'auv_sim.graph.composed'] + (
                ['--free'] if self.free else []) + ['--ros-args']
            for node in self.nodes:
                if node not in own:
                    argv += ['--params-file', str(self.params[node.name])]
            self.children.append(Child('composed', argv, env, self.log_dir / 'composed.log',
                                       self.run_dir))
        for node in own:
            argv = executable(node.executable, self.via_ros2_run) + [
                '--ros-args', '-r', f'__node:={node.name}',
                '--params-file', str(self.params[node.name])]
            self.children.append(Child(node.name, argv, env,
                                       self.log_dir / f'{node.name}.log', self.run_dir,
                                       cpus=self.placement.get(node.name),
                                       via_ros2_run=self.via_ros2_run))

    def _child(self, name: str) -> Child:
        for c in self.children:
            if c.name == name:
                return c
        raise KeyError(name)

    def watch(self, signals: RunSignals) -> int:
        """Until the plant is done (0), a fault (1) or a signal (130)."""
        plant = self._child('composed' if self.composed and not self.free else 'plant')
        t0 = time.perf_counter()
        last_step, last_change = -1, t0
        last_print = 0.0
        started_at = None
        waiting = False             # a node of the run is stopped and the graph waits
        n = self.scenario.steps
        dt = self.scenario.dt
        while True:
            time.sleep(0.1)
            now = time.perf_counter()
            if signals.received:
                self.failure = (f'interrupted by signal {signals.received} '
                                f'({signal.Signals(signals.received).name})')
                return signals.exit_code
            prog = _read_progress(self.progress_file)
            step = prog.get('step', -1)
            if prog.get('started') and started_at is None:
                started_at = now - prog.get('wall_since_step0', 0.0)
                self.timing['startup_s'] = started_at - t0
                # the CPU of start-up (imports, discovery), taken off the steps' below
                self.timing['cpu_at_start'] = {c.name: c.cpu_seconds()
                                               for c in self.children}
                self.timing['step_at_start'] = prog.get('step', 0)
            if prog.get('finished'):
                # the CPU of every node over the run's steps, before the stop and the
                # recorder's drain (the plant is a zombie or just done: its time is in)
                self.timing['cpu_s'] = {c.name: c.cpu_seconds() for c in self.children}
                if plant.wait(STOP_TIMEOUT) is None:
                    self.failure = 'plant finished but did not exit'
                    return EXIT_FAIL
                self.timing['wall_step0_to_end_s'] = prog.get('wall_step0_to_end')
                self.timing['latency'] = prog.get('latency')
                if plant.returncode != 0 and plant.name == 'plant':
                    self.failure = f'plant exited with {plant.exit_text(plant.returncode)}'
                    self.failed_node = plant
                    return EXIT_FAIL
                return EXIT_OK
            for child in self.children:
                code = child.returncode
                if code is not None:
                    if child is plant and code == 0:  # its final progress came after ours
                        prog = _read_progress(self.progress_file)
                        if prog.get('finished'):
                            continue
                    self.failure = (f'node {child.name} exited with {child.exit_text(code)} '
                                    f'at step {max(step, 0)} of {n}')
                    self.failed_node = child
                    return EXIT_FAIL
            if step != last_step:
                last_step, last_change = step, now
                waiting = False
            elif waiting and not any(c.stopped() for c in self.children):
                # resumed: the stall clock starts now, not at the last 'waiting' line (up to
                # stall_timeout before the SIGCONT: the first poll after it would give up
                # before the graph had a chance to take a step)
                waiting, last_change = False, now
            elif started_at is None and now - t0 > self.startup_timeout:
                self.failure = (f'graph did not start within {self.startup_timeout:.0f} s '
                                '(publishers/subscriptions not matched; see the plant log)')
                self.failed_node = plant
                return EXIT_FAIL
            elif started_at is not None and now - last_change > self.stall_timeout:
                stopped = [c.name for c in self.children if c.stopped()]
                if stopped:
                    # stopped on purpose (a debugger, Ctrl-Z): the graph waits for it,
                    # and nothing is lost (config/fastdds_localhost.xml)
                    sys.stderr.write(f'{PROG}: no progress for {now - last_change:.0f} s at '
                                     f'step {step}: {", ".join(stopped)} stopped (SIGSTOP, '
                                     'Ctrl-Z or a debugger); waiting for it\n')
                    sys.stderr.flush()
                    last_change, waiting = now, True
                    continue
                self.failure = f'no progress for {self.stall_timeout:g} s at step {step}'
                self.failed_node = plant
                return EXIT_FAIL
            if self.show_progress and started_at is not None and now - last_print >= 1.0:
                last_print = now
                elapsed = prog.get('wall_since_step0', now - started_at) or 1e-9
                sim_t = step * dt
                sys.stderr.write(f'{PROG}: t = {sim_t:8.2f} / {n * dt:g} s  '
                                 f'{sim_t / elapsed:6.1f}x real time\n')
                sys.stderr.flush()

    def stop(self, clean: bool) -> None:
        """Clean end: computing nodes first (each flushes to the recorder), then the
        recorder. Fault / signal: every node at once, the recorder included (as a
        terminal's Ctrl-C reaches a whole foreground process group): the recorder drains
        what is in flight until quiet, which it is once the others have stopped; stopped
        alone first, it would have kept recording the running graph until ``drain_max``.
        SIGINT goes to each process group, and a group is waited for until none of its
        processes is left (a node behind ``ros2 run`` included); then every group is
        SIGKILLed, so nothing outlives the run."""
        recorder = [c for c in self.children if c.name == 'recorder']
        server = [c for c in self.children if c.name == DISCOVERY_SERVER]
        others = [c for c in self.children if c not in recorder + server]
        order = [others, recorder] if clean else [recorder + others]
        for group in order + [server]:      # the discovery server after every other
            for c in group:
                c.signal(signal.SIGINT)
            timeout = RECORDER_STOP_TIMEOUT if set(recorder) & set(group) else STOP_TIMEOUT
            deadline = time.monotonic() + timeout
            for c in group:
                c.wait(max(0.1, deadline - time.monotonic()))
        for c in self.children:
            c.kill_group()


def _run_folder(args, scenario) -> Path:
    if args.out:
        return Path(args.out).resolve()
    stamp = time.strftime('%Y%m%d-%H%M%S')
    return (Path("runs") / f"{scenario.name}-{stamp}").resolve()


def main(argv: list[str] | None = None) -> int:
    """``auv-etc run``: a scenario as a ROS 2 graph; returns the exit code (``EXIT_*``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(argv)
    except SystemExit as err:   # --help (0) or a usage error (2)
        return EXIT_OK if err.code in (0, None) else EXIT_USAGE
    from auv_sim.scenario import load_scenario

    try:
        scenario = load_scenario(args.scenario, args.overrides)
    except ScenarioError as err:
        print(f'auv-etc: invalid scenario: {err}', file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:
        print(f'auv-etc: invalid scenario: {err}', file=sys.stderr)
        return EXIT_USAGE
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f'{PROG}: --domain-id must be in 0..232, got {args.domain_id}', file=sys.stderr)
        return EXIT_USAGE
    if not args.stall_timeout > 0:
        print(f'{PROG}: --stall-timeout must be > 0 s, got {args.stall_timeout:g}',
              file=sys.stderr)
        return EXIT_USAGE
    if args.rate is not None and not args.free:
        print(f'{PROG}: --rate {args.rate:g}: needs --free (a lockstep graph runs as fast '
              'as it can)', file=sys.stderr)
        return EXIT_USAGE
    if args.free:
        problem = free_problem(scenario, rate=args.rate)
        if problem:
            print(f'{PROG}: --free: {problem}', file=sys.stderr)
            return EXIT_USAGE
    if args.exclude_topics:
        try:
            check_exclude(scenario, args.exclude_topics)
        except LaunchError as err:
            print(f'{PROG}: {err}', file=sys.stderr)
            return EXIT_USAGE
    run_dir = _run_folder(args, scenario)
    if (run_dir / 'bag').exists():
        print(f'{PROG}: {run_dir / "bag"} exists already; choose another --out',
              file=sys.stderr)
        return EXIT_USAGE
    if args.via_ros2_run and shutil.which('ros2') is None:
        print(f'{PROG}: --via-ros2-run: "ros2" is not on PATH', file=sys.stderr)
        return EXIT_USAGE
    try:
        return _launch(args, scenario, run_dir)
    except AuvEtcError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_FAIL


def _launch(args, scenario, run_dir: Path) -> int:
    from auv_sim.graph.ros_env import lease_domain

    run_dir.mkdir(parents=True, exist_ok=True)
    lease = lease_domain(args.domain_id)
    with lease, RunSignals(hangup_log=run_dir / HANGUP_LOG,
                           exit_codes=(EXIT_INTERRUPTED, EXIT_HANGUP)) as signals:
        run = GraphRun(scenario, run_dir, lease.domain_id, composed=args.composed,
                       via_ros2_run=args.via_ros2_run, progress=not args.quiet,
                       cpu_placement_mode=args.cpu_placement,
                       exclude_topics=args.exclude_topics,
                       stall_timeout=args.stall_timeout, discovery=args.discovery,
                       free=args.free, rate=args.rate or 1.0)
        t0 = time.perf_counter()
        code = EXIT_FAIL
        try:
            run.start()
            code = run.watch(signals)
        finally:
            run.stop(clean=code == EXIT_OK)
            _remove_dead_segments()
        wall = time.perf_counter() - t0
    if code != EXIT_OK:
        print(f'{PROG}: {run.failure}', file=sys.stderr)
        node = getattr(run, 'failed_node', None)
        if node is not None:
            print(f'--- last lines of {node.log_path} ---\n{node.tail()}', file=sys.stderr)
        bag_state = 'no bag'
        if (run.bag_dir / 'metadata.yaml').is_file():
            bag_state = f'bag finalized: {run.bag_dir}'
        elif run.bag_dir.exists():
            bag_state = f'bag not finalized: {run.bag_dir}'
        print(f'{PROG}: {bag_state}; logs in {run.log_dir}', file=sys.stderr)
        return code
    from auv_sim.graph.run_report import report

    return report(args, scenario, run, wall)


def _remove_dead_segments() -> None:
    """A node that was killed (a fault, or SIGKILL at the end) leaves its 4 MiB
    shared-memory segment in RAM for good: remove those of dead processes, this run's and
    any before it (:func:`auv_sim.graph.ros_env.remove_dead_shm_segments`)."""
    from auv_sim.graph.ros_env import SHM_DIR, remove_dead_shm_segments

    # 2 s: a participant locks its segment's file as it creates it; younger ones are
    # left to a later run (a participant starting now, of another run, may be one)
    removed, freed = remove_dead_shm_segments(min_age=2.0)
    if removed:
        print(f'{PROG}: removed {removed} shared-memory segments of dead DDS processes '
              f'({freed / 2**20:.0f} MiB) from {SHM_DIR}', file=sys.stderr)


if __name__ == '__main__':
    sys.exit(main())
