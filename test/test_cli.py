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


@pytest.mark.parametrize('args, needle', [
    (('sim', 'track', '--set', 'dt=-0.01'), "key 'dt' = -0.01: must be > 0"),
    (('sim', 'formation_etc', '--set', 'vehicles.follower_1.offset=[1]'),
     "key 'vehicles.follower_1.offset' = [1]"),
    (('sim', 'track', '--set', 'nonsense=1'), "key 'nonsense' = 1: unknown key"),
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
    fake = types.ModuleType('auv_sim.report')
    fake.main = lambda argv: seen.setdefault('argv', argv) and 3
    monkeypatch.setitem(sys.modules, 'auv_sim.report', fake)
    assert cli.main(['report', 'bag_dir', '--json']) == 3
    assert seen['argv'] == ['bag_dir', '--json']
