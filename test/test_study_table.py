"""auv_sim.study.table: parts written as batches finish, compaction, resume after Ctrl-C."""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from auv_sim.study.spec import study_from_args
from auv_sim.study.sweep import prepare, run_study
from auv_sim.study.table import StudyTable, read_table

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'auv-etc'
if not EXE.exists():
    EXE = ROOT / '.venv' / 'bin' / 'auv-etc'


def test_parts_take_every_rows_keys_and_the_newest_copy_of_a_run_wins(tmp_path):
    table = StudyTable(tmp_path)
    # the first row lacks columns the second has (the design point has no swept values)
    table.write_part([{'point': -1, 'variant': 'point', 'm': 1},
                      {'point': 0, 'variant': 'point', 'param.x': 0.5, 'm': 2}])
    table.write_part([{'point': 0, 'variant': 'periodic', 'param.x': 0.5, 'm': 2.5,
                       'baseline.communication_period': 0.1}])
    assert table.done() == {(-1, 'point'), (0, 'point'), (0, 'periodic')}
    table.compact()
    assert not (tmp_path / 'parts').exists() and table.table_path.is_file()
    # as a crash between writing table.parquet and removing the parts would leave it
    table.write_part([{'point': 0, 'variant': 'point', 'param.x': 0.5, 'm': 7}])
    df = read_table(tmp_path)
    assert list(df.columns) == ['point', 'variant', 'param.x',
                                'baseline.communication_period', 'm']
    assert list(df['point']) == [-1, 0, 0] and list(df['variant']) == [
        'point', 'point', 'periodic']
    assert list(df['m']) == [1.0, 7.0, 2.5]           # int and float parts: one float column
    assert pd.isna(df['param.x'][0]) and df['param.x'][1] == 0.5
    table.compact(csv=True)
    pd.testing.assert_frame_equal(df, pd.read_parquet(tmp_path / 'table.parquet'))
    assert pd.read_csv(tmp_path / 'table.csv')['m'].tolist() == [1.0, 7.0, 2.5]


# runs of 20 s: the sweep lasts several seconds after its third part (with 5 s runs a fast
# machine finished and compacted all 98 between two polls of the Ctrl-C test)
DURATION = 'duration=20'
SWEEP = ['sweep', 'formation_etc', '--set', DURATION,
         '--grid', 'communication_trigger.A.0=0.005,0.01,0.02',
         '--random', 'vehicles.follower_1.initial_state.0=5:15', '--samples', '16',
         '--seed', '4', '--baseline', 'periodic', '--engine', 'scalar', '--batch-size', '4']


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_keeps_every_finished_batch_and_the_same_command_resumes(tmp_path):
    out = tmp_path / 'study'
    cmd = [str(EXE), *SWEEP, '--out', str(out), '--workers', '2', '--quiet']
    # Ctrl-C in a terminal: the kernel's tty driver sends SIGINT to every process of the
    # foreground process group, the sweep and its workers alike; killpg on a new session
    # does the same.
    # the Ctrl-C must land while the sweep runs: a sweep that finished before the poll saw
    # its third part (the CI machine, inside the full suite, once did all 98 runs in
    # 3.6 s unseen) is started again from nothing, up to three times
    for attempt in range(3):
        shutil.rmtree(out, ignore_errors=True)
        # SIGINT at its default in the child, as in a terminal: a test before this one
        # may leave it ignored in pytest's process, and an ignored SIGINT is inherited
        # (Python then installs no KeyboardInterrupt handler: the Ctrl-C did nothing)
        proc = subprocess.Popen(cmd, cwd=tmp_path, start_new_session=True,
                                stderr=subprocess.PIPE, text=True,
                                preexec_fn=_default_sigint)
        deadline = time.monotonic() + 60
        while (time.monotonic() < deadline and proc.poll() is None
               and len(StudyTable(out).part_paths()) < 3):
            time.sleep(0.01)
        if proc.poll() is None:
            break
        proc.communicate(timeout=60)
    else:
        pytest.fail('the sweep finished before the Ctrl-C three times')
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    saved = StudyTable(out).done()
    assert 'interrupted' in err and f'{len(saved)} runs are saved' in err
    assert 3 * 4 <= len(saved) < 2 * 49 and not (out / 'table.parquet').exists()

    again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert f'{2 * 49 - len(saved)} runs in' in again.stderr
    resumed = read_table(out)
    assert not (out / 'parts').exists()

    study = study_from_args(scenario='formation_etc', sets=[DURATION],
                            grid=['communication_trigger.A.0=0.005,0.01,0.02'],
                            random=['vehicles.follower_1.initial_state.0=5:15'], samples=16,
                            seed=4, baseline='periodic')
    run_study(prepare(study, tmp_path / 'whole'), workers=1, engine='scalar', quiet=True)
    whole = pd.read_parquet(tmp_path / 'whole' / 'table.parquet')
    assert len(whole) == 2 * 49
    pd.testing.assert_frame_equal(resumed, whole)
    assert pq.read_schema(out / 'table.parquet') == pq.read_schema(
        tmp_path / 'whole' / 'table.parquet')
