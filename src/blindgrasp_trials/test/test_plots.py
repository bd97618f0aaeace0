from pathlib import Path

import numpy as np
from matplotlib.image import imread

from blindgrasp_trials.analysis.metrics import compute_metrics
from blindgrasp_trials.analysis.plots import plot_comparison, plot_trial
from blindgrasp_trials.bags.trialdata import ContactSeries, ControllerSeries, JointSeries, ObjectSeries, TrialData


def _trial(rate: float) -> TrialData:
    t = np.arange(0.0, 3.0, 0.003)
    n = t.size
    x = np.zeros((n, 6))
    x[:, 5] = 0.6 * (1 - np.exp(-t * rate))
    goal = np.tile([0, 0, 0, 0, 0, 0.6], (n, 1))
    ctrl = ControllerSeries(t, x, goal, goal, np.tile([0.008] * 3 + [0.06] * 3, (n, 1)), np.zeros(n, bool),
                            np.full(n, 2, np.uint8), np.zeros((n, 6)))  # fmt: skip
    quat = np.stack([np.zeros(n), np.zeros(n), np.sin(x[:, 5] / 4), np.cos(x[:, 5] / 4)], axis=1)
    obj = ObjectSeries(t, np.zeros((n, 3)), quat, np.zeros(n, bool), np.zeros(n, bool), -np.ones(n),
                       np.full(n, 3))  # fmt: skip
    cmd = JointSeries(t, np.zeros((n, 0)), np.zeros((n, 0)), 0.1 * np.sin(np.outer(t, np.arange(16))))
    contacts = ContactSeries(t, np.ones((n, 4), bool), np.full((n, 4), 1.5), np.full((n, 4), 1e-3))
    return TrialData(controller=ctrl, commands=cmd, object=obj, contacts=contacts, metadata={"reference_time": 0.0})


def test_trial_figures_are_written(tmp_path: Path) -> None:
    data = _trial(2.0)
    paths = plot_trial(data, compute_metrics(data), tmp_path, "synthetic")
    assert [p.name for p in paths] == ["errors.png", "torques.png", "contacts.png"]
    for p in paths:
        image = imread(p)
        assert image.shape[0] > 300
        assert image.shape[1] > 500
        assert image.std() > 0.01  # not a blank canvas


def test_comparison_figures(tmp_path: Path) -> None:
    runs = []
    for label, rate in (("0.05 kg proposed", 3.0), ("0.05 kg conventional", 1.0), ("0.20 kg proposed", 2.0)):
        data = _trial(rate)
        runs.append((label, data, compute_metrics(data)))
    grid = plot_comparison(runs, tmp_path / "grid.png", rows=("0.05 kg", "0.20 kg"), title="grid")
    single = plot_comparison(runs, tmp_path / "e6.png", components=(5,), title="e6")
    assert imread(grid).shape[0] > imread(single).shape[0]


def test_the_figures_show_the_data(tmp_path: Path) -> None:
    # The same trial plotted twice gives the same pixels; a trial that converges slower, others.
    same, other = tmp_path / "a", tmp_path / "b"
    again = tmp_path / "c"
    for out, rate in ((same, 2.0), (again, 2.0), (other, 0.5)):
        data = _trial(rate)
        plot_trial(data, compute_metrics(data), out, "synthetic")
    errors = [imread(d / "errors.png") for d in (same, again, other)]
    np.testing.assert_array_equal(errors[0], errors[1])
    assert errors[0].shape != errors[2].shape or np.abs(errors[0] - errors[2]).max() > 0.1
    # The commands are the same in both trials: so is their figure.
    np.testing.assert_array_equal(imread(same / "torques.png"), imread(other / "torques.png"))
