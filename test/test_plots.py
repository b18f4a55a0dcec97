"""Figures are written, non-trivial, and cover what the thesis shows."""
import matplotlib.image as mpimg
import numpy as np

import _synthetic as S
from auv_sim.plots import plot_all


def _check_png(path):
    img = mpimg.imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert np.std(img[..., :3]) > 0.05  # not a blank canvas


def test_single_vehicle_figures(tmp_path):
    paths = plot_all(S.single(duration=50.0, dt=0.05, triggered=True), tmp_path / 'p')
    names = [p.name for p in paths]
    assert names == ['trajectory.png', 'errors.png', 'inputs_auv.png', 'events_auv.png']
    for p in paths:
        assert p.is_file()
        _check_png(p)


def test_no_event_figure_without_trigger(tmp_path):
    names = [p.name for p in plot_all(S.single(duration=20.0, triggered=False), tmp_path)]
    assert 'events_auv.png' not in names and 'inputs_auv.png' in names


def test_formation_figures(tmp_path):
    paths = plot_all(S.formation(duration=50.0, dt=0.05), tmp_path)
    names = {p.name for p in paths}
    assert names == {'trajectory.png', 'errors.png', 'inputs_leader.png',
                     'inputs_follower_1.png', 'inputs_follower_2.png', 'communication.png'}
    for p in paths:
        _check_png(p)


def test_acoustic_channel_timeline(tmp_path):
    from auv_sim.engine import run_scenario
    from auv_sim.scenario import load_scenario

    rec = run_scenario(load_scenario('formation_etc_acoustic', ['duration=40']))
    paths = plot_all(rec, tmp_path)
    assert paths[-1].name == 'channel.png'
    _check_png(paths[-1])
    ideal = run_scenario(load_scenario('formation_etc', ['duration=5']))
    assert 'channel.png' not in [p.name for p in plot_all(ideal, tmp_path / 'ideal')]
