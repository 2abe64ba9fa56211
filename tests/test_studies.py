"""Tests of studies.py: every sensitivity choice reaches its runs (their cache key and what
they compute), a tiny sensitivity study end to end and resumed, the targets study's
distances, and the animations on a tiny case."""

import concurrent.futures
import dataclasses
import json

import numpy as np
import pytest

import dqn_numpy as dq
from experiment import experts
from experiment import figures
from experiment import figure3, runs
import reproduce
import smmotil
from experiment import stats
from experiment import studies
from experiment import sweep

TINY = runs.ExperimentConfig(episodes=3, final_window=2, moving_window=2, bootstrap_samples=200)


SETS = {"pendulum-length": experts.random_expert_set("pendulum-length", steps=60)}


class CountingExecutor(concurrent.futures.ThreadPoolExecutor):
    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        spec = args[1][0]
        self.submitted.append((spec["group"], spec["method"], spec["seed"]))
        return super().submit(fn, *args, **kwargs)


def quiet(line):
    pass


# ---------------------------------------------------------------------------------------
# Every sensitivity choice reaches its runs
# ---------------------------------------------------------------------------------------
READS = {  # choice: the methods whose runs it changes
    "default": set(), "imitation reward": set(),
    "beta=0.2": {"scotil", "smmotil"}, "beta=5": {"scotil", "smmotil"},
    "negative cost": {"scotil", "smmotil"}, "full tuple": {"smmotil"},
    "Pendulum-v1": {"scotil", "smmotil"}, "exact pool": {"scotil"}, "K=5": {"scotil", "smmotil"},
}


def test_every_sensitivity_choice_is_listed_with_the_methods_it_changes():
    assert set(READS) == set(studies.SENSITIVITY)
    for name, choice in studies.SENSITIVITY.items():
        assert set(choice.changes) <= {f.name for f in dataclasses.fields(runs.ExperimentConfig)}
        assert choice.score in ("return", "imitation_return")
        assert set(choice.envs) <= {"Pendulum", "CartPole"}


def _history(config, method):
    demos = SETS["pendulum-length"]
    history, _ = runs.run(runs.run_spec("pendulum-length", method, 0, config, demos), demos.states)
    return history


def _same(a, b):
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


@pytest.mark.parametrize("name", list(studies.SENSITIVITY))
def test_a_sensitivity_choice_changes_the_key_and_output_of_exactly_its_runs(name, monkeypatch):
    versions = []
    real = runs._make_env
    monkeypatch.setattr(rp, "_make_env", lambda e, p, v=None: versions.append(v) or real(e, p, v))
    base = dataclasses.replace(TINY, episodes=1, final_window=1, moving_window=1,
                               dqn=dq.DQNConfig(learning_starts=10**6))
    cell = dataclasses.replace(base, **studies.SENSITIVITY[name].changes)
    for method in runs.METHODS:
        keys = [sweep.result_file("r", runs.make_task("pendulum-length", method, 0, c,
                                                    SETS["pendulum-length"])) for c in (base, cell)]
        assert (keys[0] != keys[1]) == (method in READS[name]), (name, method)
        versions.clear()
        a, b = _history(base, method), _history(cell, method)
        if name == "Pendulum-v1":  # the dynamics differ only once the speed clips
            assert versions == ["v0", "v1"]
        else:
            assert _same(a, b) == (method not in READS[name]), (name, method)
        assert _same(a, _history(base, method))


# ---------------------------------------------------------------------------------------
# The study end to end
# ---------------------------------------------------------------------------------------
@pytest.fixture
def no_plots(monkeypatch):
    calls = []
    monkeypatch.setattr(figures, "plot_sensitivity", lambda study, folder: calls.append(folder))
    monkeypatch.setattr(figures, "plot_targets", lambda study, folder: calls.append(folder))
    return calls


CHOICES = ["default", "beta=5", "full tuple", "imitation reward"]


@pytest.mark.slow
def test_a_tiny_sensitivity_study_runs_each_distinct_run_once_and_resumes(tmp_path, no_plots):
    config = dataclasses.replace(TINY, episodes=4)
    with CountingExecutor() as ex:
        study = studies.run_sensitivity(["pendulum-length"], CHOICES, 2, executor=ex,
                                        results_dir=tmp_path, config=config, expert_sets=SETS,
                                        progress=quiet)
    # default: 2 methods x 2 seeds; beta=5: 4 more; full tuple: SMMOTIL's 2 (its SCOTIL runs
    # are the default's); imitation reward: the default runs again
    assert len(ex.submitted) == 10
    cells = study["cells"]["pendulum-length"]
    assert list(cells) == CHOICES and study["n_cells"] == 4
    assert study["expected_by_chance"] == pytest.approx(4 * 0.05)
    for t in cells.values():
        assert t["ci_low"] <= t["difference"] <= t["ci_high"]
        assert t["difference"] == pytest.approx(t["smmotil_mean"] - t["scotil_mean"], abs=1e-12)
        assert "holm_significant" in t
    assert cells["full tuple"]["scotil_mean"] == cells["default"]["scotil_mean"]
    assert cells["full tuple"]["smmotil_mean"] != cells["default"]["smmotil_mean"]
    assert cells["beta=5"]["scotil_mean"] != cells["default"]["scotil_mean"]
    assert cells["imitation reward"]["difference"] != cells["default"]["difference"]
    on_disk = json.loads((tmp_path / "sensitivity.json").read_text())
    assert on_disk["cells"] == json.loads(json.dumps(study["cells"]))
    assert no_plots == [tmp_path]
    lines = stats.format_sensitivity(study).splitlines()
    assert [line.split(" | ")[1] for line in lines[2:6]] == CHOICES
    with CountingExecutor() as ex:
        again = studies.run_sensitivity(["pendulum-length"], CHOICES, 2, executor=ex,
                                        results_dir=tmp_path, config=config, expert_sets=SETS,
                                        progress=quiet)
    assert ex.submitted == [] and again["cells"] == study["cells"]


def test_a_cell_compares_the_final_window_of_its_score(tmp_path, no_plots):
    config = dataclasses.replace(TINY, episodes=4)
    study = studies.run_sensitivity(["pendulum-length"], ["default", "imitation reward"], 2,
                                    executor=CountingExecutor(), results_dir=tmp_path,
                                    config=config, expert_sets=SETS, progress=quiet)
    saved = {}
    for path in tmp_path.glob("pendulum-length__*.npz"):
        method = path.name.split("__")[1]
        with np.load(path) as f:
            saved.setdefault(method, []).append((np.mean(f["return"][-2:]),
                                                 np.mean(f["imitation_return"][-2:])))
    cells = study["cells"]["pendulum-length"]
    for i, name in ((0, "default"), (1, "imitation reward")):
        for m in runs.METHODS:
            assert cells[name][f"{m}_mean"] == pytest.approx(np.mean([x[i] for x in saved[m]]))


def test_a_choice_that_does_not_apply_to_an_env_has_no_cell(tmp_path, no_plots):
    sets = {"cartpole-length": experts.random_expert_set("cartpole-length", steps=200)}
    config = dataclasses.replace(TINY, episodes=2, final_window=2, scotil_exact_pool=True)
    study = studies.run_sensitivity(["cartpole-length"], ["default", "Pendulum-v1"], 2,
                                    executor=CountingExecutor(), results_dir=tmp_path,
                                    config=config, expert_sets=sets, progress=quiet)
    assert list(study["cells"]["cartpole-length"]) == ["default"] and study["n_cells"] == 1


@pytest.mark.parametrize("kwargs, error, name", [
    ({"choices": ["beta=7"]}, ValueError, "choices"),
    ({"choices": "default"}, TypeError, "choices"),
    ({"settings": ["pendulum"]}, ValueError, "settings"),
    ({"seeds": 0}, ValueError, "seeds"),
    ({"results_dir": None}, TypeError, "results_dir"),
    ({"expert_sets": {"pendulum-length": experts.random_expert_set("cartpole-length", 5)}}, ValueError,
     "expert_sets"),
])
def test_run_sensitivity_refuses_bad_arguments_before_any_run(tmp_path, monkeypatch, kwargs, error, name):
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    args = {"settings": ["pendulum-length"], "choices": ["default"], "seeds": 2,
            "results_dir": tmp_path, "config": TINY, "expert_sets": SETS, "progress": quiet,
            **kwargs}
    with pytest.raises(error, match=rf"\b{name}\b"):
        studies.run_sensitivity(**args)


# ---------------------------------------------------------------------------------------
# Targets: distances to the experts' mixture and barycenter
# ---------------------------------------------------------------------------------------
def test_the_pooled_demonstrations_are_at_distance_zero_from_their_mixture():
    rng = np.random.default_rng(0)
    demos = [rng.normal(size=(50, 2)) for _ in range(3)]
    d = studies.target_distances(np.concatenate(demos), demos, rng, draws=3)
    assert d["mixture"] < 1e-12 and d["barycenter"] > 1e-4


def test_the_barycenter_of_identical_experts_is_their_mixture():
    rng = np.random.default_rng(1)
    demo = rng.normal(size=(40, 3))
    agent = rng.normal(0.5, 1.0, size=(40, 3))
    d = studies.target_distances(agent, [demo, demo.copy(), demo.copy()], rng, draws=4)
    assert d["mixture"] > 0.1
    assert d["barycenter"] == pytest.approx(d["mixture"], rel=1e-12)


def test_target_distances_are_the_mean_over_draws_of_the_sliced_costs():
    demos = [np.random.default_rng(i).normal(i, 1.0, size=(20, 2)) for i in range(3)]
    states = np.random.default_rng(9).normal(size=(30, 2))
    d = studies.target_distances(states, demos, np.random.default_rng(5), draws=2, K=7)
    scale = smmotil.Standardizer.fit(demos)
    x, ds = scale.transform(states), [scale.transform(e) for e in demos]
    rng = np.random.default_rng(5)
    mix, bary = [], []
    for _ in range(2):
        theta = smmotil.sample_directions(7, 2, rng)
        mix.append(smmotil.sliced_w2_squared(x, np.concatenate(ds), theta))
        bary.append(np.sum(smmotil.barycenter_w2_costs(x, ds, theta)))
    assert d == {"mixture": pytest.approx(np.mean(mix), rel=1e-12),
                 "barycenter": pytest.approx(np.mean(bary), rel=1e-12)}


@pytest.mark.parametrize("low, high, start", [(-2.0, -0.1, "SMMOTIL nearer"), (0.1, 2.0, "SCOTIL nearer"),
                                              (-1.0, 1.0, "no significant"), (-1.0, 0.0, "no significant")])
def test_the_nearness_verdict_reads_the_sign_of_the_interval(low, high, start):
    assert studies._nearness_verdict({"ci_low": low, "ci_high": high}).startswith(start)


def test_a_tiny_targets_study_reuses_the_figure_3_runs(tmp_path, no_plots, monkeypatch):
    monkeypatch.setattr(studies, "TARGET_DRAWS", 1)
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: None)
    config = dataclasses.replace(TINY, episodes=2, final_window=2)
    figure3.run_experiment(["pendulum-length"], list(runs.METHODS), 2, executor=CountingExecutor(),
                      results_dir=tmp_path, config=config, expert_sets=SETS, progress=quiet)
    with CountingExecutor() as ex:
        out = studies.run_targets(["pendulum-length"], 2, executor=ex, results_dir=tmp_path,
                                  config=config, expert_sets=SETS, progress=quiet)
    assert ex.submitted == []
    entry = out["panels"]["pendulum-length"]
    assert entry["experts"] == 5 and set(entry["runs"]) == set(runs.METHODS)
    for r in entry["runs"].values():
        assert len(r["to_mixture"]) == 2 and r["ci_low"] <= r["bary_minus_mix_mean"] <= r["ci_high"]
    assert json.loads((tmp_path / "targets.json").read_text())["seeds"] == [0, 1]
    text = studies.format_targets(out)
    assert text.startswith("pendulum-length (5 experts)") and "SMMOTIL − SCOTIL" in text


def test_the_targets_ablation_runs_both_methods_without_the_degenerate_expert(tmp_path,
                                                                              no_plots,
                                                                              monkeypatch):
    monkeypatch.setattr(studies, "TARGET_DRAWS", 1)
    made = []
    real = runs.make_task
    monkeypatch.setattr(rp, "make_task", lambda *a: made.append(a) or real(*a))
    sets = {"cartpole-mass": experts.random_expert_set("cartpole-mass", steps=30, seed=2)}
    config = dataclasses.replace(TINY, episodes=2, final_window=2, scotil_atoms=50)
    outs = []
    for _ in range(2):  # the second time from the saved runs: the same numbers
        with CountingExecutor() as ex:
            outs.append(studies.run_targets(["cartpole-mass"], 2, executor=ex,
                                            results_dir=tmp_path, config=config,
                                            expert_sets=sets, progress=quiet))
    assert list(outs[0]["panels"]) == ["cartpole-mass", "cartpole-mass-4experts"]
    assert json.dumps(outs[0]) == json.dumps({**outs[1], "computed_runs": 8,
                                              "seconds": outs[0]["seconds"]})
    assert outs[1]["computed_runs"] == 0
    full = sets["cartpole-mass"]
    left_out = studies.DEGENERATE[1]
    ablated = [a[4] for a in made if len(a[4].states) == 4]
    assert len(ablated) == 8 and {a.setting for a in ablated} == {"cartpole-mass"}
    kept = [i for i in range(5) if i != left_out]
    for expert_set in ablated:     # the other four experts, in Table 1's order, with their meta
        assert all(np.array_equal(a, full.states[i]) for a, i in zip(expert_set.states, kept))
        assert list(expert_set.meta) == [full.meta[i] for i in kept]
    entry = outs[0]["panels"]["cartpole-mass-4experts"]
    assert entry["experts"] == 4 and len(entry["experts_to_mixture"]) == 4
    assert set(entry["runs"]) == set(runs.METHODS)
    for r in entry["runs"].values():   # per run d(barycenter) − d(mixture), then its mean
        gaps = np.subtract(r["to_barycenter"], r["to_mixture"])
        assert r["bary_minus_mix_mean"] == pytest.approx(gaps.mean(), abs=1e-12)
    saved = sorted(p.name.split("__")[0] for p in tmp_path.glob("*.npz"))
    assert saved == ["cartpole-mass"] * 4 + ["cartpole-mass-4experts"] * 4


@pytest.mark.parametrize("study", ["sensitivity", "targets"])
def test_a_study_whose_run_crashes_names_the_run_and_writes_nothing(study, tmp_path,
                                                                   no_plots, monkeypatch):
    def crash(spec, *demonstrations):
        if spec["method"] == "smmotil" and spec["seed"] == 1:
            raise ArithmeticError("no reward")
        return real(spec, *demonstrations)
    real = runs.run
    monkeypatch.setattr(rp, "run", crash)
    call = {"sensitivity": lambda **k: studies.run_sensitivity(["pendulum-length"], ["default"],
                                                               2, **k),
            "targets": lambda **k: studies.run_targets(["pendulum-length"], 2, **k)}[study]
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError, match=r"smmotil', 1\).*ArithmeticError\('no reward"):
            call(executor=ex, results_dir=tmp_path, config=TINY, expert_sets=SETS,
                 progress=quiet)
    assert not list(tmp_path.glob("*.json")) and no_plots == []


# ---------------------------------------------------------------------------------------
# Animations
# ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_make_animations_writes_the_experts_and_agents_gifs(tmp_path, monkeypatch):
    image = pytest.importorskip("PIL.Image", reason="Pillow (a matplotlib dependency) reads GIFs")
    pytest.importorskip("animations", reason="animations.py draws the GIFs")
    short = {"pendulum-length": experts.random_expert_set("pendulum-length", steps=6)}
    monkeypatch.setattr(rp, "load_experts", lambda setting: short[setting])
    monkeypatch.setattr(experts, "load_experts", lambda setting, data_dir=None: short[setting])
    config = dataclasses.replace(TINY, episodes=1, final_window=1, moving_window=1,
                                 dqn=dq.DQNConfig(max_steps=6, learning_starts=10**6),
                                 scotil_exact_pool=True)
    lines = []
    written = studies.make_animations(tmp_path, ["pendulum-length"], config=config,
                                      progress=lines.append)
    assert set(written) == {tmp_path / "experts_pendulum-length.gif",
                            tmp_path / "agents_pendulum-length.gif"}
    for path, frames in written.items():
        with image.open(path) as gif:
            assert gif.format == "GIF" and gif.n_frames == frames >= 1
    assert sum("greedy return" in line for line in lines) == 2
