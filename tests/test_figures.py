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
def test_a_figure3_curve_equal_to_another_says_so_shows_both_and_gets_no_band_of_its_own():
    summary = _summary(("cartpole-length",))
    methods = summary["settings"]["cartpole-length"]["methods"]
    methods["constant"] = methods["true_reward_matched"]
    (ax,) = figures.plot_figure3(summary).axes
    setting, same = ax.get_title().split("\n")
    assert setting == "cartpole-length" and sorted(same.split(" = ")) == [
        "DQN on true reward, matched scale", "constant reward"]
    z = {line.get_label(): line.get_zorder() for line in ax.get_lines()}
    assert z["constant reward"] > z["DQN on true reward, matched scale"]
    assert len(ax.collections) == len(figures.STYLE) - 1      # one band per distinct curve


def test_figure3s_run_kinds_have_distinct_colours():
    colours = [colour for _, colour, _ in figures.STYLE.values()]
    assert len(set(colours)) == len(colours)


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
    assert rows == [["default", "agent on Pendulum-v1", "sharpness β = 5"], ["", "", ""],
                    ["default", "sharpness β = 5"]]
    assert fig.axes[2].get_ylim() == (1.5, -0.5)                  # two rows, the first on top
    points = [line for line in fig.axes[0].get_lines() if line.get_marker() == "o"]
    assert [line.get_markerfacecolor() != "white" for line in points] == [True, False, False]
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["95 % interval excludes 0",
                                                                  "95 % interval contains 0"]
    assert (tmp_path / "sensitivity.png").read_bytes()[:4] == b"\x89PNG"


def test_every_sensitivity_choice_has_a_readable_row_label():
    from experiment import studies
    assert set(figures.CHOICE_LABELS) == set(studies.SENSITIVITY)
    assert not [v for v in figures.CHOICE_LABELS.values() if "=" in v and " = " not in v]


def test_a_forest_axis_spans_the_intervals_and_zero_but_leaves_out_one_far_beyond_the_others():
    assert figures.axis_limits([(-10.0, 10.0), (-5.0, 12.0), (170.0, 190.0)]) == pytest.approx(
        (-12.2, 14.2))                             # 170..190 is over 4 x the median reach, 12
    assert figures.axis_limits([(5.0, 10.0), (2.0, 30.0)]) == pytest.approx((-3.0, 33.0))


@slow
def test_an_interval_far_beyond_the_others_is_clipped_at_the_edge_with_its_value_written():
    rows = {f"beta={b}": {"difference": 0.0, "ci_low": -10.0, "ci_high": 10.0} for b in (0.2, 5)}
    rows["default"] = {"difference": 181.6, "ci_low": 178.0, "ci_high": 185.0}
    study = {"choices": {"default": "", "beta=0.2": "", "beta=5": ""},
             "cells": {"cartpole-length": rows}, "confidence": 0.95}
    (ax,) = figures.plot_sensitivity(study).axes
    assert ax.get_xlim() == pytest.approx((-12.0, 12.0))
    assert [t.get_text() for t in ax.texts] == ["+182 [+178, +185]"]
    edge = [line for line in ax.get_lines() if line.get_marker() == ">"]
    assert len(edge) == 1 and edge[0].get_xdata()[0] == pytest.approx(12.0)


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
def test_the_targets_scatter_has_one_legend_for_all_panels_and_says_how_to_read_the_diagonal():
    runs = {"scotil": {"to_mixture": [0.1], "to_barycenter": [0.3]},
            "smmotil": {"to_mixture": [0.5], "to_barycenter": [0.1]}}
    fig = figures.plot_targets({"panels": {"a": {"runs": runs}, "b": {"runs": runs}}})
    assert len(fig.legends) == 1 and not [ax for ax in fig.axes if ax.get_legend()]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[-1] == "equally near both targets" and labels[0].startswith("SCOTIL")
    for ax in fig.axes:   # below the diagonal: nearer the barycenter; above: the mixture
        assert sorted(t.get_text().replace("\n", " ") for t in ax.texts) == [
            "nearer the barycenter", "nearer the mixture"]


@slow
def test_redraw_draws_the_pngs_of_the_json_saved_in_a_folder(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(_summary(("pendulum-length",))))
    assert figures.redraw(tmp_path) == ["summary.json"]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["figure3.png",
                                                             "figure3_pendulum-length.png"]


@slow
def test_redraw_redraws_every_committed_png_from_the_committed_json(tmp_path):
    """Each committed PNG is one redraw makes from the committed JSON: same names, and the
    same size in pixels (a PNG left from older plotting code has another layout)."""
    from experiment.prepare import FIGURES_DIR

    def size(path):                                 # PNG header: width, height at bytes 16..24
        return int.from_bytes(path.read_bytes()[16:20], "big"), int.from_bytes(
            path.read_bytes()[20:24], "big")
    for path in FIGURES_DIR.glob("*.json"):
        (tmp_path / path.name).write_bytes(path.read_bytes())
    assert "regime.json" in figures.redraw(tmp_path)
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(
        p.name for p in FIGURES_DIR.glob("*.png"))
    for path in tmp_path.glob("*.png"):
        assert size(path) == size(FIGURES_DIR / path.name), path.name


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
    from experiment.prepare import FIGURES_DIR, REPO_DIR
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
    from experiment.prepare import FIGURES_DIR, REPO_DIR
    cells = json.loads((FIGURES_DIR / "regime.json").read_text())["cells"].values()
    readme = (REPO_DIR / "README.md").read_text().replace("\n", " ")
    assert "No regime favours SMMOTIL" in readme
    assert all(c["score"]["ci_low"] <= 0 for c in cells)
    far = [c for c in cells if c["separation"] > 1 and c["score"]["holm_significant"]]
    assert far
    for c in far:
        cited = f"{c['score']['difference']:+.1f} at {c['separation']:.1f}".replace("-", "−")
        assert cited in readme, cited
    # the cells it rests on: each far cell's competence, and whether an expert fails
    scale = json.loads((FIGURES_DIR / "regime.json").read_text())["scale"]
    competence = [figures.expert_competence(c["expert_eval_returns"],
                                            **scale[figures.experts.SETTINGS[c["setting"]][0]])
                  for c in far]
    for value in competence:
        assert f"{value:+.2f}".replace("-", "−") in readme, value
    assert ("one expert fails its own task" in readme) == all(v < figures.FAILING for v in competence)


def test_competence_is_the_lowest_expert_return_between_random_0_and_the_dqn_1():
    assert figures.expert_competence([200.0, 3.0, 180.0], 20.0, 180.0) == pytest.approx(-17 / 160)
    assert figures.expert_competence([-300.0, -250.0], -1200.0, -240.0) == pytest.approx(900 / 960)
    with pytest.raises(ValueError, match="returns"):
        figures.expert_competence([], 20.0, 180.0)
    with pytest.raises(ValueError, match="random and true_reward"):
        figures.expert_competence([1.0], 20.0, 20.0)


def test_a_regime_cell_is_named_in_words_by_its_env_parameter_and_knobs():
    def label(setting, knob, spread=1, cut=None):
        return figures.cell_label({"setting": setting, "knob": knob, "spread": spread, "cut": cut})
    assert label("pendulum-length", "table 1") == "Pendulum, rod length: Table 1's experts"
    assert label("cartpole-length", "spread + cut", 2, 8) == (
        "CartPole, half the pole length: experts spread ×2, one cut to 8 states")
    assert label("pendulum-length", "cut", cut=2).endswith(": one expert cut to 2 states")
    assert label("cartpole-length", "spread", 4).endswith(": experts spread ×4")
    assert label("cartpole-mass", "ablation").startswith("CartPole, cart mass: ")


def test_crowded_positions_are_spread_apart_in_order_and_others_stay():
    at = figures.spread_apart([0.5, 0.1, 0.5, 0.51, 0.995], gap=0.03)
    assert at[1] == 0.1 and at[0] <= at[2] <= at[3]                   # order kept
    ordered = np.sort(at)
    assert np.all(np.diff(ordered) >= 0.03 - 1e-12) and ordered[-1] <= 1 - 0.015 + 1e-12
    assert np.array_equal(figures.spread_apart([0.2, 0.8], gap=0.03), [0.2, 0.8])


def _regime_cell(setting, knob, separation, returns, lengths, spread=1, cut=None):
    t = {"difference": -10.0, "ci_low": -20.0, "ci_high": 5.0}
    return {"setting": setting, "knob": knob, "spread": spread, "cut": cut,
            "separation": separation, "expert_eval_returns": returns, "demo_lengths": lengths,
            "score": t, "nearness": t}


def _rings(ax):
    return [line for line in ax.get_lines() if line.get_markerfacecolor() == "none"]


@slow
def test_the_regime_map_rings_a_cell_with_a_failing_expert_and_names_its_cells_in_words():
    scale = {"CartPole": {"true_reward": 154.35, "random": 22.5}}
    cells = {"cartpole-mass": _regime_cell("cartpole-mass", "table 1", 3.4, [3.0] + [200.0] * 4,
                                           [2] + [200] * 4),
             "cartpole-length": _regime_cell("cartpole-length", "table 1", 0.13, [200.0] * 5,
                                             [200] * 5),
             "cartpole-length-cut2": _regime_cell("cartpole-length", "cut", 0.25, [200.0] * 5,
                                                  [2] + [200] * 4, cut=2)}
    fig = figures.plot_regime({"cells": cells, "scale": scale, "confidence": 0.9})
    top, bottom = fig.axes[:2]
    for ax in (top, bottom):      # the 2-state expert of return 3 fails; a 2-state cut does not
        assert [ring.get_xdata()[0] for ring in _rings(ax)] == [3.4]
    assert sorted(t.get_text() for t in top.texts) == ["1", "2", "3"]  # by separation
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:3] == ["1  CartPole, half the pole length: Table 1's experts",
                          "2  CartPole, half the pole length: one expert cut to 2 states",
                          "3  CartPole, cart mass: Table 1's experts"]
    assert any("competence < 0.5" in text for text in legend)
    assert any("90 % interval excludes 0" in text for text in legend)
    assert len(fig.legends) == 1 and not [ax for ax in fig.axes if ax.get_legend()]


@slow
def test_the_committed_regime_map_rings_cartpole_mass_and_not_cartpole_length():
    from experiment.prepare import FIGURES_DIR
    study = json.loads((FIGURES_DIR / "regime.json").read_text())
    top = figures.plot_regime(study).axes[0]
    ringed = {ring.get_xdata()[0] for ring in _rings(top)}
    assert study["cells"]["cartpole-mass"]["separation"] in ringed
    assert study["cells"]["cartpole-length"]["separation"] not in ringed


@slow
def test_the_picture_has_a_readable_title_its_legend_off_the_data_and_the_barycenter_on_top():
    pic = {"cell": "cartpole-length-cut2", "mixture": [[0.0, 0.0]], "barycenter": [[1.0, 1.0]],
           "agents": {"scotil": [[[0.5, 0.5]]], "smmotil": [[[0.2, 0.1]]]},
           "explained": [0.5, 0.3]}
    cells = {"cartpole-length-cut2": _regime_cell("cartpole-length", "cut", 0.25, [200.0] * 5,
                                                  [2] + [200] * 4, cut=2)}
    (ax,) = figures.plot_picture({"picture": pic, "cells": cells}).axes
    assert ax.get_title().startswith("CartPole, half the pole length: one expert cut to 2 states")
    assert ax.get_legend() is None and len(ax.figure.legends) == 1
    z = {c.get_label(): c.get_zorder() for c in ax.collections}
    assert z.pop("barycenter (SMMOTIL's target)") > max(z.values())   # drawn on top of all
