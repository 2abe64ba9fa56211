"""Tests of experiment/animations.py: a tiny GIF has the promised frames, is written
atomically, and bad input is refused naming the argument."""

import re

import numpy as np
import pytest

from experiment import sweep
from experiment.animations import animate

PIL = pytest.importorskip("PIL.Image", reason="Pillow comes with matplotlib")


def _swing(n):
    theta = np.linspace(np.pi, 0.0, n)
    return np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)


def test_gif_has_one_frame_per_stride_of_the_longest_trajectory(tmp_path):
    path = tmp_path / "two.gif"
    n = animate([_swing(7), _swing(3)], "Pendulum", [1.0, 0.5], ["a", "b"], path, stride=2)
    assert n == 4                                   # ceil(7 / 2); the short one holds
    with PIL.open(path) as gif:
        assert gif.n_frames == 4 and gif.size[0] > gif.size[1]
    assert [p.name for p in tmp_path.iterdir()] == ["two.gif"]   # no temporary file left


def test_cartpole_gif_replaces_an_old_file(tmp_path):
    path = tmp_path / "cart.gif"
    path.write_bytes(b"old")
    states = np.zeros((5, 4))
    states[:, 0] = np.linspace(-1.0, 1.0, 5)
    assert animate([states], "CartPole", [0.5], ["cart"], path, fps=10, stride=1) == 5
    with PIL.open(path) as gif:
        assert gif.n_frames == 5


@pytest.mark.parametrize("kwargs, error, shown", [
    ({"env_name": "Acrobot"}, ValueError, r"\benv_name\b.*'Acrobot'"),
    ({"titles": ["a", "b"]}, ValueError, r"\btitles\b.*1, 1, 2"),
    ({"trajectories": [np.zeros((3, 4))]}, ValueError, r"trajectories\[0\].*\(3, 4\)"),
    ({"trajectories": [np.zeros((0, 3))]}, ValueError, r"trajectories\[0\].*\(0, 3\)"),
    ({"stride": 0}, ValueError, r"\bstride\b.*got 0"),
    ({"stride": 1.5}, TypeError, r"\bstride\b.*1\.5"),
    ({"fps": True}, TypeError, r"\bfps\b.*True"),
    ({"lengths": [-1.0]}, ValueError, r"\blength\b.*-1\.0"),
])
def test_bad_input_is_refused_naming_the_argument_and_the_value(tmp_path, kwargs, error, shown):
    args = {"trajectories": [_swing(3)], "env_name": "Pendulum", "lengths": [1.0],
            "titles": ["a"], "path": tmp_path / "x.gif", **kwargs}
    with pytest.raises(error, match=shown):
        animate(**args)
    assert not any(tmp_path.iterdir())


def test_a_gif_that_cannot_be_written_stops_naming_it_and_leaves_the_folder_as_it_was(tmp_path):
    (tmp_path / "two.tmp.gif").write_bytes(b"a user's file")
    (tmp_path / "two.gif").mkdir()                            # a folder where the GIF goes
    with pytest.raises(sweep.SaveFailed, match=re.escape(str(tmp_path / "two.gif"))):
        animate([_swing(3)], "Pendulum", [1.0], ["a"], tmp_path / "two.gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.gif", "two.tmp.gif"]
    assert (tmp_path / "two.tmp.gif").read_bytes() == b"a user's file"
