"""What ``ros2 launch auv_etc formation_etc.launch.py`` starts and what ends it, as data.

No ``launch``/``rclpy`` import: ``launch/formation_etc.launch.py`` turns a
:class:`LaunchPlan` into launch actions one for one, and this module is tested without a
ROS install.

- **Nodes**: the graph of :func:`auv_sim.graph_plan.graph_nodes`, each with its params
  file, with the parameters :func:`graph_parameters` adds (the same as ``auv-etc run``):
  the recorder's progress status and the plant's ``recorder_max_lag`` (so no writer's
  history moves past a sample the recorder has not taken), the recorder's deep reader
  queue, the scenario for the bag's metadata record, SCHED_BATCH nodes and a SCHED_IDLE
  recorder.
- **Environment**: :func:`auv_sim.graph.ros_env.ros_environment` of a leased free domain
  (localhost-only Fast DDS profile), expressed as variables to set and to unset; above
  32 processes a ``discovery_server`` node first, with its server profile in its own
  ``additional_env``, every other node its client (as ``auv-etc run`` does);
  ``localhost_only:=false`` keeps the user's DDS settings, ``domain_id:=N`` pins the
  domain. The lease (an flock) lives in the plan, which the launch file's exit handlers
  hold until ``ros2 launch`` ends.
- **End** (:meth:`LaunchPlan.on_exit`): the plant exiting with 0 after step N ends the
  launch (``Shutdown``: launch sends every other node SIGINT, one after the other in
  reverse start order, over about 10 s for formation_50's 104 under the real launch
  3.4.3; each computing node then
  waits for the recorder's acknowledgements of its last messages while the recorder keeps
  taking messages until none came for ``drain_quiet`` s, then closes the bag). A node
  stopped by SIGINT (Ctrl-C) ends it as launch's own Ctrl-C does. Any other exit before
  that is a fault: the launch is shut down the same way and ``ros2 launch``
  exits 1 (an exception in an event handler is how launch returns non-zero:
  ``launch/launch_service.py`` ``run_async``).
- **Stop timeouts**: launch escalates SIGINT to SIGTERM after ``sigterm_timeout`` s
  (default 5) and the recorder treats a second signal as "skip the drain"; so the
  recorder gets the launcher's :data:`RECORDER_STOP_TIMEOUT`, the other
  nodes :data:`STOP_TIMEOUT` (more than their acknowledgement wait).
"""
from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from auv_sim.validation import AuvEtcError

#: The node whose exit ends the launch.
ENDS_WITH = 'plant'

# The bounds of a run, for the launcher (auv_sim.graph.launcher) and the launch file alike.
#: Seconds a node gets to exit after SIGINT.
STOP_TIMEOUT = 20.0
#: Seconds the recorder gets to drain its queues and close the bag after SIGINT.
RECORDER_STOP_TIMEOUT = 60.0
RECORDER_QUEUE_DEPTH = 100_000   # recorder's KEEP_LAST reader depth (see GraphRun)
# The recorder runs on idle CPU (SCHED_IDLE: its reception threads then take several
# messages a wake-up); the plant stays at most this many steps ahead of what it has in
# the bag. Writers keep 1000 samples for retransmission (so a sample lost on the way can
# still be sent again), and a step is ~21 messages into the recorder's shared-memory port,
# whose queue holds 16384 (> 500 steps). 200 steps held the plant back now and then on a
# 2-core machine (formation_etc 400 s: 8.6x against 9.7x with the guard out of the way).
RECORDER_MAX_LAG = 500


class LaunchPlanError(AuvEtcError):
    """A launch argument is invalid (names the argument and the value)."""


class LaunchFault(AuvEtcError):
    """A node exited before the run was over, or the plant failed."""


def graph_parameters(scenario, *, bag_dir: Path, progress_file: Path | None = None,
                     composed: bool = False, free: bool = False,
                     rate: float = 1.0) -> dict[str, dict]:
    """Per-node parameters on top of :func:`auv_sim.graph.ros_params.node_parameters` (its
    ``extra``), for the launcher and the launch file alike.

    Parameters
    ----------
    scenario : Scenario
    bag_dir : Path
        The bag directory the recorder creates.
    progress_file : Path, optional
        Where the plant writes its progress (the launcher watches it).
    composed : bool
        All nodes in one process (no scheduling, no recorder lag bound).
    free : bool
        Free-running (:func:`free_parameters`).
    rate : float
        Free-running: the plant's real-time factor.
    """
    from auv_sim.graph import ros_params
    from auv_sim import graph_plan

    nodes = graph_plan.graph_nodes(scenario, recording=True)
    plan = graph_plan.topic_plan(scenario, recording=True)
    multi = not composed
    # Scheduling (multi-process): every lockstep node SCHED_BATCH, so that a woken node
    # does not preempt the one that is still publishing its step; the recorder on idle
    # CPU (SCHED_IDLE), with the plant at most RECORDER_MAX_LAG steps ahead of it.
    extra = {n.name: {'scheduling': 'batch'} for n in nodes
             if multi and n.role != 'recorder'}
    extra.setdefault('plant', {})['recorder_max_lag'] = RECORDER_MAX_LAG if multi else 0
    if progress_file is not None:
        extra['plant']['progress_file'] = str(progress_file)
    # The recorder takes ~20 messages a step; on a loaded machine it can fall behind by
    # more than the design's KEEP_LAST 1000, and its reader history would then drop the
    # oldest unread sample. A deeper reader queue (depth is not part of QoS matching)
    # keeps every message.
    extra['recorder'] = {'output': str(bag_dir), 'min_publishers': 1,
                         'qos_depth': RECORDER_QUEUE_DEPTH,
                         'types': [t.type for t in plan.values()],
                         'scenario': ros_params.scenario_json(scenario),
                         'dt': float(scenario.dt)}
    # log time = publication step also for topics stamped with their data's time
    counters = graph_plan.publication_counters(scenario)
    if counters:
        extra['recorder']['publication_counters'] = [
            f'{topic} {status} {index}' for topic, (status, index) in counters.items()]
    if free:
        return free_parameters(scenario, extra, rate=rate)
    if multi:
        extra['recorder'].update(
            # the topics of every step (the markers come every markers_period only)
            progress_topics=[t for t in plan if t.startswith('/sim/')
                             and t != graph_plan.MARKERS_TOPIC], scheduling='idle')
    return extra


#: s the free-running plant waits, once its own topics matched, before step 0: the
#: followers' reference and the broadcast (topics between other nodes) match meanwhile.
FREE_START_DELAY = 1.0
#: Writer history of every free node of a recorded run: depth is not part of QoS
#: matching, and a recorder that falls behind for a moment still gets every sample.
FREE_HISTORY_DEPTH = 1000


def free_parameters(scenario, extra: dict, *, rate: float) -> dict[str, dict]:
    """``extra`` of a lockstep graph made free-running (``auv-etc run --free``): every
    node ``mode: free`` on normal scheduling, its writers' history deep and its readers
    reliable and as deep (``lossless_inputs``: every sample acted on, so that the run
    compares with the engine); the plant at ``rate`` times real time,
    waiting for its peers and their announcements; the computing nodes announcing
    themselves once their topics matched, with time zero at the plant's start; the
    recorder logging receive time on sim time, ``/rosout`` recorded too (the
    nodes' logs, parameter changes included)."""
    from auv_sim import graph_plan

    plan = graph_plan.topic_plan(scenario, recording=True)
    for node in graph_plan.graph_nodes(scenario, recording=True):
        params = extra.setdefault(node.name, {})
        params.pop('scheduling', None)
        if node.role == 'recorder':
            # the events executor: the poll executor's pass over every subscription each
            # 5 ms costs per second of wall time, which a free run has many of
            params.update(log_time='receive', use_sim_time=True, executor='events',
                          topics=[t.name for t in plan.values()] + [ROSOUT],
                          types=[t.type for t in plan.values()] + [ROSOUT_TYPE])
            params.pop('publication_counters', None)
            continue
        params.update(mode='free', history_depth=FREE_HISTORY_DEPTH, lossless_inputs=True)
        params.pop('recorder_max_lag', None)
        if node.role == 'plant':
            params.update(rate=float(rate), wait_for_peers=True,
                          start_delay=FREE_START_DELAY)
        else:
            # time zero at the plant's start; no use_sim_time: they act on the stamps,
            # and /clock would cost each a Python callback a step
            params.update(time_zero=0.0, announce=True)
    return extra


#: Why a free-running formation cannot filter its followers' odometry (yet).
FREE_FILTERED_FORMATION = (
    'navigation_filter.kind={kind} in a formation: not free-running yet (a follower\'s '
    'controller would update its filter with the next sample before its guidance\'s '
    'reference of the last one came back, which the filter\'s prediction needs in '
    'between); the lockstep graph (without --free) and the engines run it')


def free_problem(scenario, *, rate: float | None) -> str:
    """Why ``auv-etc run --free`` cannot run this (empty: it can)."""
    if rate is not None and not (rate > 0 and rate < float('inf')):
        return f'--rate must be a real-time factor > 0, got {rate:g}'
    if scenario.is_formation and scenario.navigation_filter.kind != 'none':
        return FREE_FILTERED_FORMATION.format(kind=scenario.navigation_filter.kind)
    return ''


def free_figures(timing: dict, steps_wall, *, rate: float) -> dict:
    """``graph.rate`` (asked), ``latency_s`` (the plant's: count, late (> dt),
    late_samples, p50, p99, max, min) and ``cpu_cores`` (CPU seconds of every process of
    the run over the steps' wall time), from the launcher's ``timing`` of the run."""
    cpu, start = timing.get('cpu_s') or {}, timing.get('cpu_at_start') or {}
    used = [cpu[n] - start.get(n, 0.0) for n in cpu if cpu[n] is not None]
    return {'rate': rate,
            'latency_s': timing.get('latency'),
            'cpu_cores': sum(used) / steps_wall if steps_wall and used else None}


#: The nodes' log topic, and its type (rclpy's rosout publisher).
ROSOUT, ROSOUT_TYPE = '/rosout', 'rcl_interfaces/msg/Log'


@dataclass(frozen=True)
class NodeLaunch:
    """One node process: ``ros2 run auv_etc <executable> --ros-args -r __node:=<name>
    --params-file <params_file>``, as ``launch_ros.actions.Node`` starts it."""

    name: str
    executable: str
    params_file: Path
    sigterm_timeout: float
    #: variables set for this process alone (``additional_env``): the discovery server's
    #: profile
    additional_env: dict = field(default_factory=dict)


@dataclass
class LaunchPlan:
    """Everything the launch file does, decided (see the module docstring)."""

    scenario: object
    run_dir: Path
    bag_dir: Path
    nodes: list[NodeLaunch]
    set_env: dict[str, str]
    unset_env: list[str]
    domain_id: int
    lease: object = field(default=None, repr=False)   # DomainLease held for the launch

    def on_exit(self, name: str, returncode: int, *,
                shutting_down: bool) -> tuple[str, bool] | None:
        """Verdict on a node process that exited.

        Returns
        -------
        (str, bool) or None
            The reason to shut the launch down and whether that is due to SIGINT, or None
            (an exit the shutdown itself caused). A node stopped by SIGINT (exit 130, or
            killed by it: -2) was interrupted, not faulty: Ctrl-C in a terminal reaches
            every process of the group at once, and a node may exit before launch has
            handled its own SIGINT. Then the shutdown is one due to SIGINT, which launch
            does not signal again when interactive (``execute_local.py``
            ``__on_shutdown``: ``send_sigint=not due_to_sigint or
            context.noninteractive``); non-interactive (``ros2 launch -n``, the default
            when stdin is not a terminal: CI, a script) it does, and the recorder takes
            a second SIGINT within a second of the first for the same Ctrl-C
            (:class:`auv_sim.graph.recorder_spin.Stop`); one that comes later (launch
            signals the nodes one by one: 10 s for 104) makes it skip what is left of
            its drain.

        Raises
        ------
        LaunchFault
            The plant failed, or another node exited while the run was going on.
        """
        if shutting_down:
            return None
        if returncode in (130, -signal.SIGINT):
            return f'node {name} stopped by SIGINT (exit {returncode})', True
        if name == ENDS_WITH:
            if returncode == 0:
                return (f'{ENDS_WITH} finished step {self.scenario.steps}: run over, bag '
                        f'{self.bag_dir}', False)
            raise LaunchFault(f'node {ENDS_WITH} exited with code {returncode}; bag '
                              f'{self.bag_dir} holds what was recorded')
        raise LaunchFault(f'node {name} exited with code {returncode} before {ENDS_WITH} '
                          f'finished; bag {self.bag_dir} holds what was recorded')


def _flag(name: str, value: str) -> bool:
    text = str(value).strip().lower()
    if text in ('true', '1', 'yes', 'on'):
        return True
    if text in ('false', '0', 'no', 'off'):
        return False
    raise LaunchPlanError(f'launch argument {name}:={value!r}: true or false')


def _rate(value: str) -> float:
    import math

    try:
        rate = float(str(value).strip())
    except ValueError as err:
        raise LaunchPlanError(f'launch argument rate:={value!r}: a real-time factor > 0'
                              ) from err
    if not (math.isfinite(rate) and rate > 0):
        raise LaunchPlanError(f'launch argument rate:={value!r}: a real-time factor > 0')
    return rate


def _domain(value: str) -> int | None:
    text = str(value).strip()
    if not text:
        return None
    try:
        domain = int(text)
    except ValueError as err:
        raise LaunchPlanError(f'launch argument domain_id:={value!r}: an integer 0..232 '
                              f'or empty (lease a free one)') from err
    if not 0 <= domain <= 232:
        raise LaunchPlanError(f'launch argument domain_id:={value!r}: must be in 0..232')
    return domain


def environment_changes(domain_id: int, *, localhost_only: bool,
                        base: dict | None = None, participants: int = 0,
                        profile_dir: Path | None = None, role: str = 'simple'
                        ) -> tuple[dict[str, str], list[str]]:
    """(variables to set, variables to unset) that turn ``base`` (default: this process's
    environment) into the node environment: :func:`auv_sim.graph.ros_env.ros_environment`
    (for ``participants`` and the discovery ``role``, a profile of their own in
    ``profile_dir`` when needed), or with ``localhost_only=False`` only
    ``ROS_DOMAIN_ID``."""
    from auv_sim.graph.ros_env import ros_environment

    base = dict(os.environ if base is None else base)
    if localhost_only:
        target = ros_environment(domain_id, base, participants=participants,
                                 profile_dir=profile_dir, role=role)
    else:
        target = dict(base, ROS_DOMAIN_ID=str(domain_id))
    set_env = {k: v for k, v in target.items() if base.get(k) != v}
    unset = sorted(k for k in base if k not in target)
    return set_env, unset


def make_plan(scenario: str, *, overrides: str = '', out: str = '',
              localhost_only: str = 'true', domain_id: str = '',
              base_env: dict | None = None, free: str = 'false',
              rate: str = '1.0') -> LaunchPlan:
    """The plan for the launch arguments (all strings, as launch hands them over).

    Parameters
    ----------
    scenario : str
        Preset name or scenario file.
    overrides : str
        Whitespace-separated ``key=value`` items, as ``--set`` of ``auv-etc run``.
    out : str
        Run folder (``bag/``, ``params/``, ``scenario.json``); default
        ``runs/<scenario name>-<stamp>`` in the current folder.
    localhost_only : str
        ``true`` (default): the project's localhost-only profile; ``false``: the user's.
    domain_id : str
        Empty (default): lease a free domain for the launch's lifetime; else pin it.
    base_env : dict, optional
        The environment the launch runs in (default ``os.environ``).
    free : str
        ``true``: free-running, as ``auv-etc run --free``
        (:func:`free_parameters`); ``false`` (default): lockstep.
    rate : str
        Free-running: the plant's real-time factor (> 0).

    Raises
    ------
    LaunchPlanError, ScenarioError
        Bad argument or scenario: raised before any process starts.
    """
    import json

    from auv_sim.graph import ros_params

    from auv_sim import graph_plan
    from auv_sim.bags.bag_record import RUN_BAG, SCENARIO_FILE
    from auv_sim.graph.ros_env import (DISCOVERY_SERVER, PROFILE_VARIABLES, discovery_for,
                                       lease_domain, node_role, ros_environment,
                                       run_participants)
    from auv_sim.scenario import load_scenario, scenario_to_dict

    local = _flag('localhost_only', localhost_only)
    pinned = _domain(domain_id)
    free_running = _flag('free', free)
    factor = _rate(rate)
    sc = load_scenario(scenario, overrides.split())
    problem = free_problem(sc, rate=None) if free_running else ''
    if problem:
        raise LaunchPlanError(f'launch argument free:=true: {problem}')
    run_dir = Path(out or Path('runs') / f'{sc.name}-{time.strftime("%Y%m%d-%H%M%S")}')
    run_dir = run_dir.resolve()
    bag_dir = run_dir / RUN_BAG
    if bag_dir.exists():
        raise LaunchPlanError(f'launch argument out:={out!r}: {bag_dir} exists already')
    params = ros_params.write_params_files(
        sc, run_dir / 'params', recording=True,
        extra=graph_parameters(sc, bag_dir=bag_dir, free=free_running, rate=factor))
    (run_dir / SCENARIO_FILE).write_text(
        json.dumps(scenario_to_dict(sc), indent=1, sort_keys=True))
    nodes = [NodeLaunch(n.name, n.executable, params[n.name],
                        RECORDER_STOP_TIMEOUT if n.role == 'recorder' else STOP_TIMEOUT)
             for n in graph_plan.graph_nodes(sc, recording=True)]
    lease = lease_domain(pinned)
    # as auv-etc run does (auv_sim.graph.launcher): a discovery server above 32 processes
    discovery = discovery_for(len(nodes)) if local else 'simple'
    participants = run_participants(len(nodes), discovery)
    set_env, unset = environment_changes(lease.domain_id, localhost_only=local,
                                         base=base_env, participants=participants,
                                         profile_dir=run_dir, role=node_role(discovery))
    if discovery == 'server':
        server_env = ros_environment(lease.domain_id, {}, participants=participants,
                                     profile_dir=run_dir, role='server')
        server_params = run_dir / 'params' / f'{DISCOVERY_SERVER}.params.yaml'
        server_params.write_text(json.dumps(     # JSON is YAML; the run names its server
            {DISCOVERY_SERVER: {'ros__parameters': {'run': str(run_dir)}}}) + '\n')
        # first, and it stops last by itself (it waits until it is alone): Ctrl-C
        # reaches every process of the group at once
        nodes.insert(0, NodeLaunch(
            DISCOVERY_SERVER, DISCOVERY_SERVER, server_params,
            RECORDER_STOP_TIMEOUT + STOP_TIMEOUT,
            {k: server_env[k] for k in PROFILE_VARIABLES}))
    return LaunchPlan(scenario=sc, run_dir=run_dir, bag_dir=bag_dir, nodes=nodes,
                      set_env=set_env, unset_env=unset, domain_id=lease.domain_id,
                      lease=lease)
