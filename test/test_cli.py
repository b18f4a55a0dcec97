"""The ``auv-etc`` console script, through a real subprocess."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'auv-etc'
if not EXE.exists():
    EXE = ROOT / '.venv' / 'bin' / 'auv-etc'


def run(*args, timeout=120):
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def test_sim_json_is_one_object_on_stdout():
    p = run('sim', 'track_etc', '--set', 'duration=2', '--json')
    assert p.returncode == 0, p.stderr
    obj = json.loads(p.stdout)  # exactly one JSON document, nothing else
    assert p.stdout.count('\n') == 1
    assert obj['scenario'] == 'track_etc' and obj['dt'] == 0.01 and obj['duration'] == 2.0
    v = obj['vehicles']['auv']
    assert len(v['final_error']) == 3 and len(v['max_abs_tau']) == 2
    assert len(v['saturated_fraction']) == 2
    assert v['actuator_updates']['tau_u']['count'] >= 1
    assert set(v['actuator_updates']['tau_r']) >= {'count', 'max_interval', 'min_interval'}


def test_sim_formation_json_keys():
    p = run('sim', 'formation_etc', '--set', 'duration=1', '--json')
    assert p.returncode == 0, p.stderr
    obj = json.loads(p.stdout)
    assert set(obj['vehicles']) == {'leader', 'follower_1', 'follower_2'}
    assert 'actuator_updates' not in obj['vehicles']['leader']
    assert set(obj['formation']) == {'follower_1', 'follower_2'}
    assert set(obj['formation']['follower_1']) >= {'final_error_m', 'mean_error_m_after_150s'}
    link = obj['communication']['leader_velocity']
    assert link['messages'] >= 1 and set(link) >= {'messages', 'max_interval', 'last_time'}


def test_sim_table_plots_and_out(tmp_path):
    p = run('sim', 'formation', '--set', 'duration=0.5', '--plots', str(tmp_path / 'plots'),
            '--out', str(tmp_path / 'run.npz'))
    assert p.returncode == 0, p.stderr
    assert 'follower_1' in p.stdout and 'leader_velocity' in p.stdout
    assert (tmp_path / 'plots' / 'communication.png').is_file()
    data = np.load(tmp_path / 'run.npz')
    assert data['t'].shape == (51,)
    assert data['follower_2.state'].shape == (51, 6)
    assert data['formation.broadcast_steps'].size == 51  # continuous link: every step
    assert json.loads(str(data['summary_json']))['scenario'] == 'formation'


def test_sim_csv(tmp_path):
    out = tmp_path / 'run.csv'
    p = run('sim', 'stabilize_etc', '--set', 'duration=0.3', '--out', str(out))
    assert p.returncode == 0, p.stderr
    rows = list(csv.reader(out.open()))
    assert rows[0][:4] == ['k', 't', 'auv.x', 'auv.y']
    assert len(rows) == 1 + 31
    assert float(rows[1][2]) == 15.0 and rows[1][rows[0].index('auv.tau_u_event')] == '1'


def test_sim_out_holds_the_current(tmp_path):
    from auv_sim.model import world_velocity

    cur = 'current={kind: constant, speed: 0.2, direction: 0.5}'
    for suffix in ('npz', 'csv'):
        out = tmp_path / f'run.{suffix}'
        p = run('sim', 'track', '--set', 'duration=0.3', '--set', cur, '--out', str(out))
        assert p.returncode == 0, p.stderr
        if suffix == 'npz':
            got = np.load(out)['current']
        else:
            rows = list(csv.reader(out.open()))
            i = rows[0].index('current.c_x')
            assert rows[0][i + 1] == 'current.c_y'
            got = np.array([[float(r[i]), float(r[i + 1])] for r in rows[1:]])
        np.testing.assert_array_equal(got, np.tile(world_velocity(0.2, 0.5), (31, 1)))
    p = run('sim', 'track', '--set', 'duration=0.3', '--out', str(tmp_path / 'calm.npz'))
    assert 'current' not in np.load(tmp_path / 'calm.npz').files


@pytest.mark.parametrize('args, needle', [
    (('sim', 'track', '--set', 'dt=-0.01'), "key 'dt' = -0.01: must be > 0"),
    (('sim', 'formation_etc', '--set', 'vehicles.follower_1.offset=[1]'),
     "key 'vehicles.follower_1.offset' = [1]"),
    (('sim', 'track', '--set', 'nonsense=1'), "key 'nonsense' = 1: unknown key"),
    (('sim', 'formation_stabilize', '--set', 'formation.guidance=pursuit'),
     "key 'formation.guidance' = 'pursuit': must be one of los, slot"),
    (('run', 'formation_etc', '--set', 'communication_trigger.signal=odometry'),
     "key 'communication_trigger.signal' = 'odometry'"),
    (('sim', 'stabilize_smooth_etc', '--set', 'gains.omega_g=0'),
     "key 'gains.omega_g' = 0: must be > 0"),
    # integral LOS's gain
    (('sim', 'formation_etc', '--set', 'formation.guidance=ilos', '--set',
      'formation.ilos.sigma=-0.05'), "key 'formation.ilos.sigma' = -0.05: must be >= 0"),
    (('sim', 'formation_etc', '--set', 'formation.ilos.sigma=.nan'),
     "key 'formation.ilos.sigma' = nan: must be finite"),
    (('run', 'formation_etc', '--set', 'formation.ilos.sigma=[0.1]'),
     "key 'formation.ilos.sigma' = [0.1]: must be a number"),
    (('sim', 'formation_etc', '--set', 'formation.ilos={sigma: 0.1, tau: 2}'),
     "key 'formation.ilos.tau' = 2: unknown key"),
    (('sim', 'no_such_scenario'), 'no such scenario preset'),
    (('sim', 'track', '--out', 'x.txt'), 'unsupported suffix'),
    (('sim',), 'SCENARIO'),
    (('frobnicate',), 'invalid choice'),
])
def test_bad_input_exit_2_without_traceback(args, needle):
    p = run(*args)
    assert p.returncode == 2
    assert needle in p.stderr
    assert 'Traceback' not in p.stderr and p.stdout == ''


def test_bad_file_names_the_file(tmp_path):
    bad = tmp_path / 'mine.yaml'
    bad.write_text((ROOT / 'config' / 'track.yaml').read_text().replace('dt: 0.01', 'dt: fast'))
    p = run('sim', str(bad), '--json')
    assert p.returncode == 2 and p.stdout == ''
    assert f"{bad}: key 'dt' = 'fast': must be a number" in p.stderr


def test_model_disagreement_warns_on_stderr_only():
    sets = []
    for k, v in dict(m11=120e3, m22=172.9e3, m33=636e5, d11=215e2, d22=97e3,
                     d33=636e5).items():
        sets += ['--set', f'model.{k}={v!r}']
    p = run('sim', 'track', '--set', 'duration=0.1', '--json', *sets)
    assert p.returncode == 0, p.stderr
    json.loads(p.stdout)
    assert 'warning' in p.stderr and 'c = 0.604' in p.stderr


def test_list_and_show():
    p = run('list')
    assert p.returncode == 0 and 'formation_etc' in p.stdout
    p = run('show', 'track', '--set', 'dt=0.02')
    assert p.returncode == 0 and 'dt: 0.02' in p.stdout


def test_show_round_trips_integral_los(tmp_path):
    from dataclasses import replace

    from auv_sim.scenario import load_scenario

    sets = ['formation.guidance=ilos', 'formation.ilos.sigma=0.125']
    p = run('show', 'formation_etc', *[x for s in sets for x in ('--set', s)])
    assert p.returncode == 0, p.stderr
    assert 'guidance: ilos' in p.stdout and 'ilos: {sigma: 0.125}' in p.stdout
    shown = tmp_path / 'shown.yaml'
    shown.write_text(p.stdout)
    again = load_scenario(str(shown))
    assert (again.guidance, again.ilos.sigma) == ('ilos', 0.125)
    assert again == replace(load_scenario('formation_etc', sets), source=again.source)


def test_progress_only_after_delay():
    import io

    from auv_sim.cli import Progress

    quiet = io.StringIO()
    prog = Progress('x', stream=quiet, delay=60.0)
    prog(10, 100)
    prog.finish()
    assert quiet.getvalue() == ''
    loud = io.StringIO()
    prog = Progress('x', stream=loud, delay=0.0)
    prog(25, 100)
    prog.finish()
    assert '25.0 %' in loud.getvalue() and 'done in' in loud.getvalue()


def test_delegated_subcommands_pass_argv_and_exit_code(monkeypatch):
    import types

    from auv_sim import cli

    seen = {}
    fake = types.ModuleType('auv_sim.bags.report')
    fake.main = lambda argv: seen.setdefault('argv', argv) and 3
    monkeypatch.setitem(sys.modules, 'auv_sim.bags.report', fake)
    assert cli.main(['report', 'bag_dir', '--json']) == 3
    assert seen['argv'] == ['bag_dir', '--json']


# -- long missions and diverged runs (issue 8, points 4 and 5) -----------------------------

def test_sim_record_every_keeps_every_nth_row_and_the_whole_summary(tmp_path):
    full = run('sim', 'track_etc', '--set', 'duration=20', '--json')
    out = tmp_path / 'run.csv'
    dec = run('sim', 'track_etc', '--set', 'duration=20', '--record-every', '30', '--json',
              '--out', str(out), '--plots', str(tmp_path / 'plots'))
    assert full.returncode == 0 and dec.returncode == 0, dec.stderr
    a, b = json.loads(full.stdout), json.loads(dec.stdout)
    b.pop('files')
    assert a == b        # single vehicle, ETC: no sum whose order changes
    rows = list(csv.reader(out.open()))
    k = [int(r[0]) for r in rows[1:]]
    assert k == list(range(0, 2000, 30)) + [2000]
    t = [float(r[1]) for r in rows[1:]]
    np.testing.assert_allclose(t, np.array(k) * 0.01, rtol=1e-12)
    # a row's event flag: an update since the previous row (k = 0: the first update)
    flags = [int(r[rows[0].index('auv.tau_u_event')]) for r in rows[1:]]
    assert flags[0] == 1 and 0 < sum(flags) <= len(flags)
    assert (tmp_path / 'plots' / 'inputs_auv.png').is_file()


def test_sim_record_every_must_be_a_positive_integer():
    for bad in ('0', '-3', 'x'):
        p = run('sim', 'track', '--record-every', bad)
        assert p.returncode == 2 and '--record-every' in p.stderr and 'Traceback' not in p.stderr
    p = run('sim', 'track', '--set', 'record_every=1.5')
    assert p.returncode == 2 and "key 'record_every' = 1.5" in p.stderr


def test_sim_too_large_for_the_memory_is_refused_at_once():
    import time

    # the CLI in a process that reports its own peak RSS (VmHWM) when main returns
    code = ('import sys; from auv_sim.cli import main; c = main(sys.argv[1:]); '
            'hwm = open("/proc/self/status").read().split("VmHWM:")[1].split()[0]; '
            'print("VmHWM", hwm, file=sys.stderr); sys.exit(c)')
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, '-c', code, 'sim', 'track', '--set', 'dt=1e-9',
                        '--set', 'duration=1'], capture_output=True, text=True, timeout=60,
                       cwd=ROOT)
    assert p.returncode == 2, p.stderr
    assert time.monotonic() - t0 < 20
    assert '1000000000 steps' in p.stderr and 'GB of memory' in p.stderr
    n = int(p.stderr.split('--record-every ')[1].split()[0])
    assert n > 1 and 'Traceback' not in p.stderr
    # nothing allocated: the peak is that of an interpreter with numpy and the scenario
    hwm_kb = int(p.stderr.split('VmHWM ')[1].split()[0])
    assert hwm_kb < 200_000, hwm_kb


def test_sim_diverged_run_exit_1_with_what_was_computed(tmp_path):
    out = tmp_path / 'run.npz'
    p = run('sim', 'track', '--set', 'dt=2', '--set', 'duration=2000', '--out', str(out))
    assert p.returncode == 1
    assert "the run diverged: vehicle 'auv'" in p.stderr and 'Traceback' not in p.stderr
    step = int(p.stderr.split('at step ')[1].split()[0])
    assert f't = {2 * step:g} s' in p.stderr
    assert 'x_e [m]' in p.stdout          # the summary of the part computed
    data = np.load(out)
    assert 0 < data['auv.state'].shape[0] <= step + 1
    assert np.isfinite(data['auv.state'][:step]).all()
    p = run('sim', 'track', '--set', 'dt=2', '--set', 'duration=2000', '--json')
    assert p.returncode == 1
    assert json.loads(p.stdout)['error']['step'] == step


def test_sim_warns_of_a_slot_beyond_the_vehicles_reach():
    # follower_1 20 m off diagonally with a fifth of the surge force: the JSON's warnings
    # and the table's last line name it; a feasible run has none
    over = ['--set', 'vehicles.follower_1.offset=[-20,20]', '--set',
            'limits.surge_force_limit=1', '--set', 'duration=30']
    p = run('sim', 'formation_etc', *over, '--json')
    assert p.returncode == 0, p.stderr
    obj = json.loads(p.stdout)
    (line,) = obj['warnings']
    assert line.startswith('follower_1: its slot demands up to ') and 'reachable 5.59 m/s' in line
    demand = obj['formation']['follower_1']['slot_demand']
    assert demand['time_over_limits_s'] > 1 and demand['reachable_speed_mps'] == 1 / 0.179
    table = run('sim', 'formation_etc', *over)
    assert table.returncode == 0, table.stderr
    assert table.stdout.rstrip().splitlines()[-1] == f'warning: {line}'
    assert 'slot demand (112)' in table.stdout
    fine = json.loads(run('sim', 'formation_etc', '--set', 'duration=30', '--json').stdout)
    assert fine['warnings'] == []
