"""Tests of experiment/regime.py: the two knobs (a cut demonstration, spread experts), the
separation they move, and the study end to end on tiny runs."""

import concurrent.futures
import dataclasses
import json

import numpy as np
import pytest

import smmotil
from experiment import experts, figure3, figures, prepare, regime, runs, stats, sweep

TINY = runs.ExperimentConfig(episodes=3, final_window=2, moving_window=2, bootstrap_samples=200,
                             scotil_exact_pool=True)
SETS = {"pendulum-length": experts.random_expert_set("pendulum-length", steps=60)}
SPREAD = {("pendulum-length", 2): experts.ExpertSet(
    "pendulum-length", experts.random_expert_set("pendulum-length", steps=40, seed=5).states,
    tuple({"params": p} for p in regime.spread_params("pendulum-length", 2)))}
CELLS = [regime.Cell("pendulum-length"), regime.Cell("pendulum-length", cut=8),
         regime.Cell("pendulum-length", 2)]
quiet = lambda line: None  # noqa: E731


class CountingExecutor(concurrent.futures.ThreadPoolExecutor):
    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        spec = args[1][0]
        self.submitted.append(tuple(spec[k] for k in ("group", "method", "seed")))
        return super().submit(fn, *args, **kwargs)


@pytest.fixture
def no_plot(monkeypatch):
    calls = []
    monkeypatch.setattr(figures, "plot_regime", lambda study, folder: calls.append(folder))
    return calls


# --- knob 1: a failing expert -------------------------------------------------------------
def test_the_cut_expert_is_the_one_farthest_from_the_agent_in_log_scale():
    assert regime.farthest_expert("pendulum-length") == 0      # 0.3 m against the agent's 1.0
    assert regime.farthest_expert("cartpole-length") == 0      # 0.1 m against 0.5 (2.0 is 4x)
    assert regime.farthest_expert("cartpole-mass") == 0        # the 0.001 kg cart


@pytest.mark.parametrize("k", [200, 8, 1])
def test_a_cut_keeps_the_chosen_experts_first_k_states_and_the_others_untouched(k):
    full = experts.random_expert_set("cartpole-length", steps=200, seed=1)
    full = dataclasses.replace(full, states=tuple(np.resize(s, (200, 4)) for s in full.states))
    cut = regime.cut_expert(full, 3, k)
    assert np.array_equal(cut.states[3], full.states[3][:k]) and len(cut.states[3]) == k
    assert all(cut.states[i] is full.states[i] for i in (0, 1, 2, 4))
    assert cut.meta[3] == {**full.meta[3], "cut_to": k} and cut.meta[0] == full.meta[0]
    assert (cut.digest() == full.digest()) == (k == 200)


@pytest.mark.parametrize("index, k, error, shown", [
    (5, 2, ValueError, r"\bindex\b.*got 5"), (0, 0, ValueError, r"\bk\b.*got 0"),
    (0, 61, ValueError, r"\bk\b.*<= 60.*got 61"), (0, 2.0, TypeError, r"\bk\b.*2\.0")])
def test_a_cut_refuses_an_index_or_length_it_cannot_take(index, k, error, shown):
    with pytest.raises(error, match=shown):
        regime.cut_expert(SETS["pendulum-length"], index, k)


def test_on_synthetic_demonstrations_the_separation_grows_as_k_falls():
    # five phase-shifted oscillations that start with the same decaying transient: the
    # shorter the cut one, the more of the barycenter's fifth sits in the transient
    t = np.arange(200)[:, None]
    noise = np.random.default_rng(0).normal(0.0, 0.05, size=(5, 200, 2))
    demos = [np.hstack([np.sin(0.1 * t + i), 3.0 * np.exp(-t / 10.0)]) + noise[i]
             for i in range(5)]
    seps = [regime.separation([demos[0][:k], *demos[1:]]) for k in regime.CUT_LENGTHS]
    assert np.all(np.diff(seps) > 0) and seps[-1] > 20 * seps[0], seps


# --- knob 2: spread dynamics --------------------------------------------------------------
def test_spread_experts_multiply_table_1s_log_distance_to_the_agent_by_s():
    assert regime.spread_params("pendulum-length", 1) == experts.expert_params("pendulum-length")
    assert [p["length"] for p in regime.spread_params("cartpole-length", 4)] == [
        0.0008, 0.0648, 16.6, 40.5, 128.0]
    assert all(p["masscart"] == 1.0 for p in regime.spread_params("cartpole-length", 2))
    with pytest.raises(ValueError, match=r"\bs\b.*got 0"):
        regime.spread_params("pendulum-length", 0)


@pytest.mark.slow
def test_spread_experts_are_trained_with_the_stated_parameters_and_cached(tmp_path):
    config = experts.ExpertConfig(episodes=1, seeds=(0,), eval_episodes=1)
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        sets = regime.ensure_spread_experts(["pendulum-length"], [4], ex, data_dir=tmp_path,
                                            config=config, progress=quiet)
    want = list(regime.spread_params("pendulum-length", 4))
    assert list(sets) == [("pendulum-length", 4)]
    assert [m["params"] for m in sets["pendulum-length", 4].meta] == want
    assert [p.name for p in tmp_path.iterdir()] == ["experts_pendulum-length-spread4.npz"]
    again = regime.ensure_spread_experts(["pendulum-length"], [4], data_dir=tmp_path,
                                         progress=pytest.fail)   # loaded, nothing trained
    assert again["pendulum-length", 4].digest() == sets["pendulum-length", 4].digest()
    (tmp_path / "experts_pendulum-length-spread2.npz").write_bytes(
        (tmp_path / "experts_pendulum-length-spread4.npz").read_bytes())
    with pytest.raises(ValueError, match=r"spread2\.npz.*'length': 0\.09"):
        regime.load_spread_experts("pendulum-length", 2, tmp_path)


def test_spread_experts_share_table_1s_cache_and_name_their_spread_and_time(tmp_path,
                                                                           monkeypatch):
    def train(env_name, params, config):  # a 'trained' expert: 3 zero states, no training
        return np.zeros((3, 3)), {"params": params, "eval_return_mean": -1.0, "demo_length": 3,
                                  "seconds": 2.0}
    monkeypatch.setattr(experts, "train_expert", train)
    lines = []
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        sets = regime.ensure_spread_experts(["pendulum-length"], [4, 2], ex, data_dir=tmp_path,
                                            progress=lines.append)
    assert list(sets) == [("pendulum-length", 2), ("pendulum-length", 4)]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "experts_pendulum-length-spread2.npz", "experts_pendulum-length-spread4.npz"]
    assert regime.load_spread_experts("pendulum-length", 4, tmp_path).digest() == sets[
        "pendulum-length", 4].digest()
    assert sorted(x for x in lines if x.startswith("expert ")) == sorted(
        f"expert pendulum-length spread {s} {p}: eval return -1.0, demo length 3, 2 s"
        for s in (2, 4) for p in regime.spread_params("pendulum-length", s))


# --- the study ----------------------------------------------------------------------------
@pytest.mark.slow
def test_the_study_reuses_figure_3s_runs_and_reloads_to_the_same_numbers(tmp_path, no_plot,
                                                                          monkeypatch):
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: None)
    monkeypatch.setattr(regime, "PICTURED", "pendulum-length-cut8")
    figure3.run_experiment(["pendulum-length"], [*runs.METHODS, *regime.SCALE], prepare.Sweep(
        2, executor=CountingExecutor(), results_dir=tmp_path, config=TINY, expert_sets=SETS,
        progress=quiet))
    outs = []
    for _ in range(2):
        with CountingExecutor() as ex:
            outs.append(regime.run_regime(CELLS, prepare.Sweep(
                2, executor=ex, results_dir=tmp_path, config=TINY, expert_sets=SETS,
                progress=quiet), SPREAD))
        outs[-1]["submitted"] = sorted(ex.submitted)
    first, again = outs
    assert first["submitted"] == sorted((g, m, s) for m in runs.METHODS for s in (0, 1)
                                        for g in ("pendulum-length",) * 2)  # cut and spread
    assert again["submitted"] == [] and again["computed_runs"] == 0
    assert json.dumps({**first, "computed_runs": 0, "seconds": 0, "submitted": 0}) == json.dumps(
        {**again, "seconds": 0, "submitted": 0})
    on_disk = json.loads((tmp_path / "regime.json").read_text())
    assert json.dumps(on_disk["cells"]) == json.dumps(first["cells"])
    cell = first["cells"]["pendulum-length-cut8"]
    assert cell["demo_lengths"] == [8, 60, 60, 60, 60]
    task = runs.make_task("pendulum-length", "smmotil", 1, TINY,
                          regime.cut_expert(SETS["pendulum-length"], 0, 8),
                          name="pendulum-length-cut8")
    saved = sweep.load_result(sweep.result_file(tmp_path, task), task)[0]
    assert cell["final"]["smmotil"][1] == np.mean(saved["return"][-2:])
    assert first["cells"]["pendulum-length-spread2"]["experts"][0] == {"length": 0.09,
                                                                      "mass": 1.0}
    assert [c["score"]["holm_significant"] for c in first["cells"].values()] == [False] * 3
    assert first["n_cells"] == 3 and no_plot == [tmp_path, tmp_path]
    assert "pendulum-length-cut8 | 1 | 8 | [8, 60, 60, 60, 60]" in regime.format_regime(first)
    pic = first["picture"]      # the pictured cell: both targets, every seed's final agent
    assert pic["cell"] == "pendulum-length-cut8" and len(pic["barycenter"]) == 200
    assert len(pic["mixture"]) == 200 and np.shape(pic["agents"]["smmotil"]) == (2, 200, 2)
    assert len(figures.plot_picture(first).axes[0].collections) == 4


def test_a_crashed_run_is_named_and_nothing_is_written(tmp_path, no_plot, monkeypatch):
    def crash(spec, *demonstrations):
        if spec["method"] == "smmotil" and spec["seed"] == 1 and spec["demos"] != good:
            raise ArithmeticError("no reward")
        return real(spec, *demonstrations)
    real, good = runs.run, SETS["pendulum-length"].digest()
    monkeypatch.setattr(runs, "run", crash)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError, match=r"cut8', 'smmotil', 1\).*ArithmeticError"):
            regime.run_regime(CELLS[:2], prepare.Sweep(2, executor=ex, results_dir=tmp_path,
                                                       config=TINY, expert_sets=SETS,
                                                       progress=quiet))
    assert not list(tmp_path.glob("*.json")) and no_plot == []


@pytest.mark.parametrize("kwargs, error, shown", [
    ({"cells": ["pendulum-length"]}, TypeError, r"\bcells\b.*'pendulum-length'"),
    ({"cells": [CELLS[0], CELLS[0]]}, ValueError, r"\bcells\b.*distinct"),
    ({"spread_sets": {}}, ValueError, r"spread_sets.*\('pendulum-length', 2\)"),
    ({"seeds": 0}, ValueError, r"\bseeds\b.*got 0")])
def test_run_regime_checks_its_arguments_before_any_run(tmp_path, monkeypatch, kwargs, error,
                                                        shown):
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    args = {"cells": CELLS, "spread_sets": SPREAD}
    fields = {"seeds": 2, "results_dir": tmp_path, "config": TINY, "expert_sets": SETS,
              "progress": quiet}
    for name, value in kwargs.items():
        (args if name in args else fields)[name] = value
    with pytest.raises(error, match=shown):
        regime.run_regime(**args, sweep_args=prepare.Sweep(**fields))


def test_the_maps_holm_correction_spans_every_cell_of_the_map(tmp_path, no_plot, monkeypatch):
    # each cell's SMMOTIL − SCOTIL is set by its demonstrations: one clear, one weaker, one
    # none; the weaker is significant alone but not among three, so Holm per cell would fail
    effect = {300: 50.0, 248: 3.0, 200: 0.0}           # total demonstration states per cell

    def run_task(spec, demonstrations=None):
        n, seed = spec["episodes"], spec["seed"]
        gap = effect[len(np.concatenate(demonstrations))] if spec["method"] == "smmotil" else 0
        states = np.zeros((4, 3)) + seed
        return {"return": np.full(n, 10.0 * seed % 7 + gap), "length": np.ones(n, dtype=np.int64),
                "imitation_return": np.zeros(n), "greedy_states": states,
                "greedy_lengths": np.array([4, 0, 0]), "seconds": np.array(0.0)}
    monkeypatch.setattr(runs, "run_task", run_task)
    config = dataclasses.replace(TINY, confidence=0.9)
    with CountingExecutor() as ex:
        study = regime.run_regime(CELLS, prepare.Sweep(4, executor=ex, results_dir=tmp_path,
                                                       config=config, expert_sets=SETS,
                                                       progress=quiet), SPREAD)
    scores = [cell["score"] for cell in study["cells"].values()]
    p_values = [t["p_value"] for t in scores]
    assert [t["holm_significant"] for t in scores] == stats.holm(p_values, 0.1)
    assert stats.holm(p_values, 0.1) != [stats.holm([p], 0.1)[0] for p in p_values]
    assert (study["n_cells"], study["expected_by_chance"]) == (3, pytest.approx(0.3))


@pytest.mark.slow
def test_the_map_draws_one_point_per_cell_in_each_row(tmp_path):
    t = {"difference": 1.0, "ci_low": -1.0, "ci_high": 3.0}
    cells = {c.name: {"setting": c.setting, "knob": c.knob, "spread": c.spread, "cut": c.cut,
                      "separation": 0.1 * (i + 1), "score": t, "nearness": t}
             for i, c in enumerate(regime.CELLS)}
    scale = {"true_reward": 150.0, "random": 50.0}
    fig = figures.plot_regime({"cells": cells, "scale": {"Pendulum": scale, "CartPole": scale}},
                             tmp_path)
    top, bottom = fig.axes[:2]
    assert top.get_xscale() == "log" and len(top.containers) == len(bottom.containers) == 15
    for c, up, down in zip(regime.CELLS, top.containers, bottom.containers):
        point = up.lines[0]     # the score over |true-reward DQN − random| = 100, per knob
        assert (point.get_xdata()[0], point.get_ydata()[0]) == (cells[c.name]["separation"], 0.01)
        assert point.get_marker() == figures.KNOB_MARKERS[c.knob] and down.lines[0].get_ydata()[0] == 1
    assert (tmp_path / "regime.png").stat().st_size > 0


def test_the_barycenter_points_of_shifted_copies_sit_on_the_middle_copy():
    base = np.random.default_rng(0).normal(0.0, 0.3, size=(100, 2))
    demos = [base + [2.0 * k, -k] for k in range(-2, 3)]
    points = regime.barycenter_points(demos, 100, np.random.default_rng(1), iterations=300)
    theta = smmotil.sample_directions(50, 2, np.random.default_rng(2))
    assert smmotil.sliced_w2_squared(points, demos[2], theta) < 1e-3
    assert smmotil.sliced_w2_squared(points, np.concatenate(demos), theta) > 1.0


def test_the_maps_table_reports_each_cells_competence_a_failing_expert_below_the_bar():
    """The table names competence (the lowest expert return between the random policy, 0,
    and the true-reward DQN, 1): cartpole-mass's 0.001 kg-cart expert fails (return 3 of
    200), cartpole-length's experts all balance."""
    from experiment.prepare import FIGURES_DIR
    study = json.loads((FIGURES_DIR / "regime.json").read_text())
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")
            for line in regime.format_regime(study).splitlines() if line.startswith("| ")}
    column = rows["cell"].index("competence")
    assert float(rows["cartpole-mass"][column]) < figures.FAILING
    assert float(rows["cartpole-length"][column]) > figures.FAILING
