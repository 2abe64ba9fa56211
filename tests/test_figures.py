"""Tests of figures.py: each plot draws what its saved dict holds and writes its PNG
atomically (drawing is slow, so those tests are marked slow); `load_saved`'s messages."""

import json

import numpy as np
import pytest

from experiment import figures

slow = pytest.mark.slow


@pytest.mark.parametrize("content", [None, "", "{not json", "[1, 2]", b"\xff\xfe"])
def test_a_missing_or_damaged_json_names_the_file_and_the_command(tmp_path, content):
    path = tmp_path / "summary.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=r"summary\.json.*python reproduce\.py --x"):
        figures.load_saved(path, "python reproduce.py --x")


def test_a_json_of_other_code_is_loaded_with_a_note_naming_the_changed_file(tmp_path, capsys):
    code, path = tmp_path / "mod.py", tmp_path / "summary.json"
    code.write_text("x = 1\n")
    path.write_text(json.dumps({"code": figures.sweep.code_digests([code]), "n": 3}))
    for text, note in (("x = 1\n", False), ("x = 1  # a comment changes no result\n", False),
                       ("x = 22\n", True)):   # only a change of the code is noted
        code.write_text(text)
        assert figures.load_saved(path, "cmd", [code])["n"] == 3
        assert ("mod.py changed" in capsys.readouterr().out) == note


def _summary(settings=("pendulum-length", "cartpole-length", "cartpole-mass")):
    methods = {m: {"curve_mean": [float(i), float(i + 1), float(i + 3)],
                   "curve_std": [0.5, 0.5, 1.0]} for i, m in enumerate(figures.STYLE)}
    return {"config": {"moving_window": 10.0},
            "settings": {s: {"env": "Pendulum", "methods": methods} for s in settings}}


@slow
def test_figure3_draws_each_run_kind_of_each_panel_and_writes_each_png(tmp_path):
    fig = figures.plot_figure3(_summary(), tmp_path)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["pendulum-length", "cartpole-length", "cartpole-mass"]
    assert len(fig.axes) == 4 and not fig.axes[3].get_visible()  # 2 x 2 grid, one left empty
    lines = axes[0].get_lines()
    assert [line.get_label() for line in lines] == [figures.STYLE[m][0] for m in figures.STYLE]
    assert np.array_equal(lines[1].get_ydata(), [1.0, 2.0, 4.0])
    assert np.array_equal(lines[1].get_xdata(), [1, 2, 3])
    assert axes[0].get_ylabel() == "true return, moving mean (10 ep.)"
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["figure3.png", "figure3_cartpole-length.png", "figure3_cartpole-mass.png",
                     "figure3_pendulum-length.png"]
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@slow
def test_figure3_without_a_folder_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fig = figures.plot_figure3(_summary(("pendulum-length",)))
    assert len(fig.axes) == 1 and not list(tmp_path.iterdir())


@slow
def test_the_sensitivity_forest_plot_marks_the_significant_cells(tmp_path):
    cells = {"pendulum-length": {"default": {"difference": 2.0, "ci_low": 1.0, "ci_high": 3.0},
                                 "beta=5": {"difference": 0.0, "ci_low": -1.0, "ci_high": 1.0}},
             "cartpole-length": {"default": {"difference": -2.0, "ci_low": -3.0, "ci_high": -1.0}}}
    study = {"choices": {"default": "", "beta=5": "", "Pendulum-v1": ""}, "cells": cells}
    fig = figures.plot_sensitivity(study, tmp_path)
    assert [ax.get_title() for ax in fig.axes] == ["pendulum-length", "cartpole-length"]
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["default", "beta=5", "Pendulum-v1"]
    significant = [line for line in fig.axes[0].get_lines() if line.get_marker() == "o"]
    assert [line.get_markerfacecolor() != "white" for line in significant] == [True, False]
    assert (tmp_path / "sensitivity.png").read_bytes()[:4] == b"\x89PNG"


@slow
def test_the_targets_scatter_has_a_point_per_run(tmp_path):
    runs = {"scotil": {"to_mixture": [0.1, 0.2], "to_barycenter": [0.3, 0.4]},
            "smmotil": {"to_mixture": [0.5, 0.6, 0.7], "to_barycenter": [0.1, 0.2, 0.3]}}
    fig = figures.plot_targets({"panels": {"pendulum-length": {"runs": runs}}}, tmp_path)
    (ax,) = fig.axes
    assert [len(c.get_offsets()) for c in ax.collections] == [2, 3]
    assert ax.get_lines()[0].get_xdata()[1] == 0.7  # the diagonal reaches the largest distance
    assert (tmp_path / "targets.png").read_bytes()[:4] == b"\x89PNG"


@slow
def test_a_failed_figure_write_leaves_no_temporary(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    def fail(self, *a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", fail)
    with pytest.raises(OSError, match="disk full"):
        figures.plot_targets({"panels": {"p": {"runs": {"scotil": {"to_mixture": [1.0],
                                                                   "to_barycenter": [1.0]}}}}},
                             tmp_path)
    assert not list(tmp_path.iterdir())
