"""``auv-etc sweep``: input errors exit 2 before anything runs; a saved study reruns exactly."""
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from auv_sim.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'auv-etc'
if not EXE.exists():
    EXE = ROOT / '.venv' / 'bin' / 'auv-etc'
SHORT = ['formation_etc', '--set', 'duration=2', '--engine', 'scalar', '--workers', '1']


@pytest.mark.parametrize('args, words', [
    (['--grid', 'communication_trigger.X=1,2'],
     ['the first point (communication_trigger.X=1) is invalid',
      "key 'communication_trigger.X' = 1: unknown key"]),
    (['--grid', 'vehicles.follower_9.offset=[1,1]'], ["follower_9"]),
    (['--random', 'dt=0.01:0.02'], ['--random needs --samples']),
    (['--random', 'dt=0.02:0.01', '--samples', '2'], ['--random dt', 'low = 0.02 > high']),
    (['--grid', 'dt'], ["--grid 'dt': expected KEY=VALUES"]),
    (['--samples', '0'], ['--samples', "'0': must be an integer >= 1"]),
    (['--baseline', 'random'], ['--baseline', "invalid choice: 'random'"]),
    (['--engine', 'nope'], ["engine 'nope'"]),
    (['--set', 'dt=-1'], ["key 'dt' = -1"]),
    (['--study', 'x.yaml'], ['--study x.yaml defines the study: SCENARIO cannot be given']),
])
def test_bad_input_exits_2_before_anything_starts(tmp_path, capsys, args, words):
    out = tmp_path / 'study'
    assert cli_main(['sweep', *SHORT, *args, '--out', str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert not out.exists()


def test_unknown_scenario_and_missing_out(tmp_path, capsys):
    assert cli_main(['sweep', 'no_such_preset', '--out', str(tmp_path / 's')]) == 2
    assert "no_such_preset" in capsys.readouterr().err
    assert cli_main(['sweep', 'formation_etc']) == 2
    assert '--out' in capsys.readouterr().err


def test_a_directory_of_another_study_is_refused(tmp_path, capsys):
    out = tmp_path / 'study'
    assert cli_main(['sweep', *SHORT, '--grid', 'communication_trigger.A.0=0.01,0.02',
                     '--out', str(out), '--quiet']) == 0
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert cli_main(['sweep', *SHORT, '--grid', 'communication_trigger.A.0=0.01,0.03',
                     '--out', str(out), '--quiet']) == 2
    err = capsys.readouterr().err
    assert f'--out {out}: holds a different study' in err and 'study.yaml' in err
    assert sorted(p.name for p in out.iterdir()) == before
    # the same study again: complete, nothing to run
    assert cli_main(['sweep', *SHORT, '--grid', 'communication_trigger.A.0=0.01,0.02',
                     '--out', str(out), '--quiet']) == 0
    assert '0 runs in' in capsys.readouterr().err


def test_cli_run_progress_csv_plot_and_a_saved_study_reruns_exactly(tmp_path):
    first = tmp_path / 'first'
    p = subprocess.run([str(EXE), 'sweep', 'formation_etc', '--set', 'duration=4',
                        '--set', 'actuator_trigger.kind=relative',
                        '--grid', 'communication_trigger.A.0=0.005,0.02',
                        '--random', 'vehicles.follower_1.initial_state.0=5:15',
                        '--samples', '2', '--seed', '5', '--baseline', 'periodic',
                        '--workers', '2', '--engine', 'scalar', '--csv', '--plot',
                        '--out', str(first)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert '100%' in p.stderr and '10/10' in p.stderr and 'run/s' in p.stderr
    assert (first / 'plots' / 'pareto_communication.png').is_file()
    assert (first / 'plots' / 'pareto_actuation.png').is_file()
    table = pd.read_parquet(first / 'table.parquet')
    assert len(pd.read_csv(first / 'table.csv')) == len(table) == 10
    second = tmp_path / 'second'
    p = subprocess.run([str(EXE), 'sweep', '--study', str(first / 'study.yaml'),
                        '--workers', '1', '--engine', 'scalar', '--quiet',
                        '--out', str(second)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    pd.testing.assert_frame_equal(table, pd.read_parquet(second / 'table.parquet'))
    assert (second / 'study.yaml').read_text() == (first / 'study.yaml').read_text()
