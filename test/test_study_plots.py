"""auv_sim.study.plots: Pareto fronts and the figures of a study directory."""
import numpy as np
import pytest
from matplotlib.image import imread

from auv_sim.study.plots import main, pareto_front, plot_study
from auv_sim.study.spec import study_from_args
from auv_sim.study.sweep import prepare, run_study


def test_pareto_front_by_hand():
    x = [5, 1, 3, 2, 4, np.nan, 3, 1]
    y = [1, 5, 2, 4, 1.5, 0.1, 3, 6]
    # (1, 5) beats (1, 6); (3, 2) beats (3, 3); (4, 1.5); (5, 1); NaN ignored
    assert pareto_front(x, y).tolist() == [1, 3, 2, 4, 0]
    assert pareto_front([], []).tolist() == []


@pytest.fixture(scope='module')
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp('plots') / 'thresholds'
    study = study_from_args(scenario='formation_etc',
                            sets=['duration=5', 'actuator_trigger.kind=relative'],
                            grid=['communication_trigger.A.0=0.002,0.01,0.05',
                                  'actuator_trigger.C.0=0.05,0.3'], baseline='periodic')
    run_study(prepare(study, out), workers=1, engine='scalar', quiet=True)
    return out


def test_study_plot_writes_both_figures(study_dir, tmp_path, capsys):
    files = plot_study(study_dir, tmp_path)
    assert [f.name for f in files] == ['pareto_communication.png', 'pareto_actuation.png']
    for f in files:
        image = imread(f)
        assert image.shape[0] > 400 and image.shape[1] > 600
        assert image[..., :3].std() > 0.05                 # not a blank canvas
    assert main(['plot', str(study_dir)]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == ['plot:', str(study_dir / 'plots' / 'pareto_communication.png'),
                       'plot:', str(study_dir / 'plots' / 'pareto_actuation.png')]


def test_study_plot_of_a_directory_without_a_table(tmp_path, capsys):
    assert main(['plot', str(tmp_path)]) == 2
    assert 'no study table' in capsys.readouterr().err
