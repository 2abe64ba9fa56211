"""Tests of figures.py: each plot draws what its saved dict holds and writes its PNG
atomically (drawing is slow, so those tests are marked slow); `load_saved`'s messages; the
notebook's helpers (wrap breaks, parameter labels)."""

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


def test_an_angle_line_breaks_exactly_where_it_wraps_across_pi():
    theta = [3.0, -3.0, -2.9, 3.1, 0.0, np.pi]       # steps: −6 and +6 wrap; −3.1 and π do not
    broken, steps = figures.break_at_wraps(theta, np.arange(6))
    nan = np.nan
    assert np.array_equal(broken, [3.0, nan, -3.0, -2.9, nan, 3.1, 0.0, np.pi], equal_nan=True)
    assert np.array_equal(steps, [0, nan, 1, 2, nan, 3, 4, 5], equal_nan=True)
    with pytest.raises(ValueError, match=r"others of its shape.*\(3,\), \(2,\)"):
        figures.break_at_wraps([0.0, 1.0, 2.0], [0, 1])


def test_a_legend_names_each_parameter_by_its_symbol_and_unit():
    assert figures.parameter_label("Pendulum", {"length": 0.3, "mass": 1.0}) == "l = 0.3 m, m = 1 kg"
    assert figures.parameter_label("CartPole", {"masscart": 0.001}) == "m_c = 0.001 kg"
    assert figures.PARAMETERS["CartPole", "length"][2] == "half the pole length"
    with pytest.raises(ValueError, match="'CartPole' parameter 'mass'.*masscart"):
        figures.parameter_label("CartPole", {"mass": 1.0})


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
    assert len(fig.legends) == 1 and not [ax for ax in fig.axes if ax.get_legend()]
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [v[0] for v in figures.STYLE.values()]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["figure3.png", "figure3_cartpole-length.png", "figure3_cartpole-mass.png",
                     "figure3_pendulum-length.png"]
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@slow
def test_a_figure3_panel_whose_constant_reward_equals_the_true_reward_says_so_and_shows_both():
    summary = _summary(("cartpole-length",))
    methods = summary["settings"]["cartpole-length"]["methods"]
    methods["constant"] = methods["true_reward_matched"]
    (ax,) = figures.plot_figure3(summary).axes
    setting, same = ax.get_title().split("\n")
    assert setting == "cartpole-length" and sorted(same.split(" = ")) == [
        "DQN on true reward, matched scale", "constant reward"]
    z = {line.get_label(): line.get_zorder() for line in ax.get_lines()}
    assert z["constant reward"] > z["DQN on true reward, matched scale"]


@slow
def test_figure3_without_a_folder_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fig = figures.plot_figure3(_summary(("pendulum-length",)))
    assert len(fig.axes) == 1 and not list(tmp_path.iterdir())


@slow
def test_the_sensitivity_forest_plot_marks_the_significant_cells_and_has_no_empty_row(tmp_path):
    two = {"default": {"difference": 2.0, "ci_low": 1.0, "ci_high": 3.0},
           "beta=5": {"difference": 0.0, "ci_low": -1.0, "ci_high": 1.0}}
    three = {**two, "Pendulum-v1": {"difference": 0.0, "ci_low": -1.0, "ci_high": 1.0}}
    cells = {"pendulum-length": three, "pendulum-mass": three, "cartpole-length": two}
    study = {"choices": {"default": "", "Pendulum-v1": "", "beta=5": ""}, "cells": cells,
             "confidence": 0.95}
    fig = figures.plot_sensitivity(study, tmp_path)
    assert [ax.get_title() for ax in fig.axes] == list(cells)
    rows = [[t.get_text() for t in ax.get_yticklabels()] for ax in fig.axes]
    assert rows == [["default", "Pendulum-v1", "beta=5"], ["", "", ""], ["default", "beta=5"]]
    assert fig.axes[2].get_ylim() == (1.5, -0.5)                  # two rows, the first on top
    points = [line for line in fig.axes[0].get_lines() if line.get_marker() == "o"]
    assert [line.get_markerfacecolor() != "white" for line in points] == [True, False, False]
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["95 % interval excludes 0",
                                                                  "95 % interval contains 0"]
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
def test_redraw_draws_the_pngs_of_the_json_saved_in_a_folder(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(_summary(("pendulum-length",))))
    assert figures.redraw(tmp_path) == ["summary.json"]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["figure3.png",
                                                             "figure3_pendulum-length.png"]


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


def test_the_readme_verdict_table_is_the_committed_summarys_number_for_number():
    """The README's verdict (interval and words per panel) is read from figures/summary.json:
    a rerun that moves a number or a word without the README following fails here."""
    from experiment.figure3 import FIGURES_DIR, REPO_DIR
    summary = json.loads((FIGURES_DIR / "summary.json").read_text())
    readme = (REPO_DIR / "README.md").read_text()
    for panel, entry in summary["settings"].items():
        d = entry["smmotil_minus_scotil"]
        row = (f"| {panel} | {d['difference']:+.1f} [{d['ci_low']:+.1f}, {d['ci_high']:+.1f}] | "
               f"{d['verdict']} |")
        assert row in readme.splitlines(), row


def test_the_readme_regime_answer_is_the_committed_maps_number_for_number():
    """The README says no cell favours SMMOTIL and cites the far cells that survive Holm, each
    as "<SMMOTIL − SCOTIL> at <separation>": both are read from figures/regime.json."""
    from experiment.figure3 import FIGURES_DIR, REPO_DIR
    cells = json.loads((FIGURES_DIR / "regime.json").read_text())["cells"].values()
    readme = (REPO_DIR / "README.md").read_text().replace("\n", " ")
    assert "No regime favours SMMOTIL" in readme
    assert all(c["score"]["ci_low"] <= 0 for c in cells)
    far = [c for c in cells if c["separation"] > 1 and c["score"]["holm_significant"]]
    assert far
    for c in far:
        cited = f"{c['score']['difference']:+.1f} at {c['separation']:.1f}".replace("-", "−")
        assert cited in readme, cited
