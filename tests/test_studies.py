"""Tests of experiment/studies.py: every sensitivity choice reaches its runs (their cache key and
what they compute); the sensitivity and targets studies end to end on tiny runs; the GIFs."""

import concurrent.futures
import dataclasses
import json

import numpy as np
import pytest

import dqn_numpy as dq
import envs
import smmotil
from experiment import experts, figure3, figures, prepare, runs, stats, studies, sweep

TINY = runs.ExperimentConfig(episodes=3, final_window=2, moving_window=2, bootstrap_samples=200)
SETS = {"pendulum-length": experts.random_expert_set("pendulum-length", steps=60)}


class CountingExecutor(concurrent.futures.ThreadPoolExecutor):
    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        self.submitted.append(tuple(args[1][0][k] for k in ("group", "method", "seed")))
        return super().submit(fn, *args, **kwargs)


quiet = lambda line: None  # noqa: E731  (a progress callback that prints nothing)


@pytest.fixture
def no_plots(monkeypatch):
    calls = []
    monkeypatch.setattr(figures, "plot_sensitivity", lambda study, folder: calls.append(folder))
    monkeypatch.setattr(figures, "plot_targets", lambda study, folder: calls.append(folder))
    return calls


# --- every sensitivity choice reaches its runs --------------------------------------------
READS = {"default": set(), "imitation reward": set(), "full tuple": {"smmotil"},
         "exact pool": {"scotil"}, **dict.fromkeys(["beta=0.2", "beta=5", "negative cost",
                                                    "Pendulum-v1", "K=5"], {"scotil", "smmotil"})}
"""Sensitivity choice -> the methods whose runs it changes."""


def test_every_sensitivity_choice_is_listed_with_the_methods_it_changes():
    assert set(READS) == set(studies.SENSITIVITY)
    for name, choice in studies.SENSITIVITY.items():
        assert set(choice.changes) <= {f.name for f in dataclasses.fields(runs.ExperimentConfig)}
        assert choice.score in ("return", "imitation_return")
        assert set(choice.envs) <= {"Pendulum", "CartPole"}


def _history(config, method):
    demos = SETS["pendulum-length"]
    return runs.run(runs.run_spec("pendulum-length", method, 0, config, demos), demos.states)[0]


def _same(a, b):
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


@pytest.mark.parametrize("name", list(studies.SENSITIVITY))
def test_a_sensitivity_choice_changes_the_key_and_output_of_exactly_its_runs(name, monkeypatch):
    versions, real = [], envs.make
    monkeypatch.setattr(envs, "make", lambda env_name, **kw:
                        versions.append(kw.get("version")) or real(env_name, **kw))
    base = dataclasses.replace(TINY, episodes=1, final_window=1, moving_window=1,
                               dqn=dq.DQNConfig(learning_starts=10**6))
    cell = dataclasses.replace(base, **studies.SENSITIVITY[name].changes)
    for method in runs.METHODS:
        keys = [sweep.result_file("r", runs.make_task("pendulum-length", method, 0, c,
                                                      SETS["pendulum-length"]))
                for c in (base, cell)]
        assert (keys[0] != keys[1]) == (method in READS[name]), (name, method)
        versions.clear()
        a, b = _history(base, method), _history(cell, method)
        if name == "Pendulum-v1":  # the dynamics differ only once the speed clips
            assert versions == ["v0", "v1"]
        else:
            assert _same(a, b) == (method not in READS[name]), (name, method)
        assert _same(a, _history(base, method))


CHOICES = ["default", "beta=5", "full tuple", "imitation reward"]


@pytest.mark.slow
def test_a_tiny_sensitivity_study_runs_each_distinct_run_once_and_resumes(tmp_path, no_plots):
    config = dataclasses.replace(TINY, episodes=4)

    def study():
        with CountingExecutor() as ex:
            return ex, studies.run_sensitivity(["pendulum-length"], CHOICES, prepare.Sweep(
                2, executor=ex, results_dir=tmp_path, config=config, expert_sets=SETS,
                progress=quiet))
    ex, first = study()
    # 2 methods x 2 seeds for default and beta=5; full tuple: SMMOTIL's; imitation reward: none
    assert len(ex.submitted) == 10
    cells = first["cells"]["pendulum-length"]
    assert list(cells) == CHOICES and first["n_cells"] == 4
    assert cells["full tuple"]["scotil_mean"] == cells["default"]["scotil_mean"]
    assert cells["full tuple"]["smmotil_mean"] != cells["default"]["smmotil_mean"]
    assert cells["beta=5"]["scotil_mean"] != cells["default"]["scotil_mean"]
    assert cells["imitation reward"]["difference"] != cells["default"]["difference"]
    assert no_plots == [tmp_path]
    lines = stats.format_sensitivity(first).splitlines()
    assert [line.split(" | ")[1] for line in lines[2:6]] == CHOICES
    ex, again = study()
    assert ex.submitted == [] and again["cells"] == first["cells"]


def test_each_cell_reads_its_choices_runs_and_holm_corrects_the_table(tmp_path, no_plots):
    sets = {**SETS, "cartpole-length": experts.random_expert_set("cartpole-length", steps=200)}
    config = dataclasses.replace(TINY, episodes=4, scotil_exact_pool=True, confidence=0.9)
    study = studies.run_sensitivity(list(sets), ["default", "imitation reward", "Pendulum-v1"],
                                    prepare.Sweep(2, executor=CountingExecutor(),
                                                  results_dir=tmp_path, config=config,
                                                  expert_sets=sets, progress=quiet))
    cells = study["cells"]
    assert {g: list(c) for g, c in cells.items()} == {  # Pendulum-v1 has no CartPole cell
        "pendulum-length": ["default", "imitation reward", "Pendulum-v1"],
        "cartpole-length": ["default", "imitation reward"]}
    for g, row in cells.items():
        for c, cell in row.items():  # the saved runs of this choice's config, its score
            choice = studies.SENSITIVITY[c]
            cfg = dataclasses.replace(config, **choice.changes)
            for m in runs.METHODS:
                tasks = [runs.make_task(g, m, s, cfg, sets[g]) for s in (0, 1)]
                finals = [np.mean(sweep.load_result(sweep.result_file(tmp_path, t), t)[0][
                    choice.score][-2:]) for t in tasks]
                assert cell[f"{m}_mean"] == pytest.approx(np.mean(finals), abs=1e-12), (g, c, m)
    flat = [cell for row in cells.values() for cell in row.values()]
    assert [c["holm_significant"] for c in flat] == stats.holm([c["p_value"] for c in flat], 0.1)
    assert (study["n_cells"], study["expected_by_chance"]) == (5, pytest.approx(0.5))
    on_disk = json.loads((tmp_path / "sensitivity.json").read_text())  # NaN == NaN as text
    assert json.dumps(on_disk["cells"]) == json.dumps(cells)


@pytest.mark.parametrize("kwargs, error, shown", [
    ({"choices": ["beta=7"]}, ValueError, r"\bchoices\b.*'beta=7'"),
    ({"choices": "default"}, TypeError, r"\bchoices\b.*'default'"),
    ({"settings": ["pendulum"]}, ValueError, r"\bsettings\b.*'pendulum'"),
    ({"seeds": 0}, ValueError, r"\bseeds\b.*got 0"),
    ({"results_dir": None}, TypeError, r"\bresults_dir\b.*NoneType"),
    ({"expert_sets": {"pendulum-length": experts.random_expert_set("cartpole-length", 5)}},
     ValueError, r"expert_sets\['pendulum-length'\].*'cartpole-length'"),
])
def test_run_sensitivity_checks_its_arguments_first(tmp_path, monkeypatch, kwargs, error, shown):
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    args = {"settings": ["pendulum-length"], "choices": ["default"]}
    fields = {"seeds": 2, "results_dir": tmp_path, "config": TINY, "expert_sets": SETS,
              "progress": quiet}
    for name, value in kwargs.items():
        (args if name in args else fields)[name] = value
    with pytest.raises(error, match=shown):
        studies.run_sensitivity(**args, sweep_args=prepare.Sweep(**fields))


# --- targets: distances to the experts' mixture and barycenter ----------------------------
@pytest.mark.parametrize("study, runs_counted", [
    (lambda sw: studies.run_sensitivity(["pendulum-length"], ["default"], sw), "20,000,000"),
    (lambda sw: studies.run_targets(["pendulum-length"], sw), "40,000,000")])   # + ablation
def test_a_study_refuses_more_runs_than_memory_holds_counting_its_own_runs(
        study, runs_counted, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    with pytest.raises(ValueError, match=rf"\bseeds\b.*: {runs_counted} runs .*memory"):
        study(prepare.Sweep(10**7, results_dir=tmp_path, config=TINY, expert_sets=SETS,
                            progress=quiet))
    assert not list(tmp_path.iterdir())                     # before any folder or lock


def test_target_distances_are_zero_to_their_own_mixture_and_the_mixture_for_identical_experts():
    rng = np.random.default_rng(0)
    demos = [rng.normal(size=(50, 2)) for _ in range(3)]
    d = studies.target_distances(np.concatenate(demos), demos, rng, draws=3)
    assert d["mixture"] < 1e-12 and d["barycenter"] > 1e-4
    demo, agent = rng.normal(size=(40, 3)), rng.normal(0.5, 1.0, size=(40, 3))
    d = studies.target_distances(agent, [demo, demo.copy(), demo.copy()], rng, draws=4)
    assert d["mixture"] > 0.1 and d["barycenter"] == pytest.approx(d["mixture"], rel=1e-12)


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


@pytest.mark.parametrize("smmotil_at, scotil_at, words", [
    ("barycenter", "mixture", "SMMOTIL nearer the barycenter than SCOTIL (mechanism holds)"),
    ("mixture", "barycenter", "SCOTIL nearer the barycenter than SMMOTIL (mechanism reversed)"),
    ("mixture", "mixture", "no significant difference (mechanism not supported)"),
])
def test_the_nearness_verdict_says_whose_agents_end_relatively_nearer_the_barycenter(
        tmp_path, no_plots, monkeypatch, smmotil_at, scotil_at, words):
    # five shifted copies of one demonstration: their barycenter is the middle copy, their
    # mixture the pooled copies; each method's agents end at one (d(bary) − d(mix) < 0, > 0)
    base = np.random.default_rng(0).normal(0.0, 0.1, size=(60, 3))
    demos = [base + [k - 2.0, 0.0, 0.0] for k in range(5)]
    sets = {"pendulum-length": dataclasses.replace(SETS["pendulum-length"], states=tuple(demos))}
    ends = {"barycenter": demos[2], "mixture": np.concatenate(demos)}
    at = {"smmotil": ends[smmotil_at], "scotil": ends[scotil_at]}

    def run_task(spec, demonstrations=None):  # a run's arrays, ending at the chosen states
        n, states = spec["episodes"], at[spec["method"]]
        return {"return": np.zeros(n), "length": np.ones(n, dtype=np.int64),
                "imitation_return": np.zeros(n), "greedy_states": states,
                "greedy_lengths": np.array([len(states), 0, 0]), "seconds": np.array(0.0)}
    monkeypatch.setattr(runs, "run_task", run_task)
    out = studies.run_targets(["pendulum-length"], prepare.Sweep(
        3, executor=CountingExecutor(), results_dir=tmp_path, config=TINY, expert_sets=sets,
        progress=quiet))
    entry = out["panels"]["pendulum-length"]
    for m, where in (("smmotil", smmotil_at), ("scotil", scotil_at)):
        r = entry["runs"][m]  # at its target, and d(bary) − d(mix) per run, then their mean
        assert np.allclose(r[f"to_{where}"], 0.0, atol=1e-9)
        assert r["bary_minus_mix_mean"] == pytest.approx(
            np.mean(np.subtract(r["to_barycenter"], r["to_mixture"])), abs=1e-12)
    assert entry["smmotil_minus_scotil_bary_minus_mix"]["verdict"] == words
    assert words in studies.format_targets(out)


def test_a_tiny_targets_study_reuses_the_figure_3_runs(tmp_path, no_plots, monkeypatch):
    monkeypatch.setattr(studies, "TARGET_DRAWS", 1)
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: None)
    config = dataclasses.replace(TINY, episodes=2, final_window=2)
    figure3.run_experiment(["pendulum-length"], list(runs.METHODS), prepare.Sweep(
        2, executor=CountingExecutor(), results_dir=tmp_path, config=config, expert_sets=SETS,
        progress=quiet))
    with CountingExecutor() as ex:
        out = studies.run_targets(["pendulum-length"], prepare.Sweep(
            2, executor=ex, results_dir=tmp_path, config=config, expert_sets=SETS,
            progress=quiet))
    assert ex.submitted == []
    entry = out["panels"]["pendulum-length"]
    assert entry["experts"] == 5 and set(entry["runs"]) == set(runs.METHODS)
    for r in entry["runs"].values():
        assert len(r["to_mixture"]) == 2 and r["ci_low"] <= r["bary_minus_mix_mean"] <= r["ci_high"]
    assert json.dumps(json.loads((tmp_path / "targets.json").read_text())) == json.dumps(out)
    text = studies.format_targets(out)
    assert text.startswith("pendulum-length (5 experts)") and "SMMOTIL − SCOTIL" in text


def test_the_ablation_leaves_out_exactly_the_0_001_kg_expert(tmp_path, no_plots, monkeypatch):
    monkeypatch.setattr(studies, "TARGET_DRAWS", 1)
    made, real = [], runs.make_task
    monkeypatch.setattr(runs, "make_task", lambda *a, **k: made.append(a[4]) or real(*a, **k))
    sets = {"cartpole-mass": experts.random_expert_set("cartpole-mass", steps=30, seed=2)}
    config = dataclasses.replace(TINY, episodes=2, final_window=2, scotil_atoms=50)
    outs = []
    for _ in range(2):  # the second time from the saved runs: the same numbers
        with CountingExecutor() as ex:
            outs.append(studies.run_targets(["cartpole-mass"], prepare.Sweep(
                2, executor=ex, results_dir=tmp_path, config=config, expert_sets=sets,
                progress=quiet)))
    assert list(outs[0]["panels"]) == ["cartpole-mass", "cartpole-mass-4experts"]
    assert json.dumps(outs[0]) == json.dumps({**outs[1], "computed_runs": 8,
                                              "seconds": outs[0]["seconds"]})
    assert outs[1]["computed_runs"] == 0
    full, ablated = sets["cartpole-mass"], [e for e in made if len(e.states) == 4]
    assert len(ablated) == 8 and {e.setting for e in ablated} == {"cartpole-mass"}
    kept = [i for i, m in enumerate(full.meta) if m["params"]["masscart"] != 0.001]
    for expert_set in ablated:     # the other four experts, in Table 1's order, with their meta
        assert all(np.array_equal(a, full.states[i]) for a, i in zip(expert_set.states, kept))
        assert list(expert_set.meta) == [full.meta[i] for i in kept]
    entry = outs[0]["panels"]["cartpole-mass-4experts"]
    assert entry["experts"] == 4 and len(entry["experts_to_mixture"]) == 4
    assert set(entry["runs"]) == set(runs.METHODS)
    saved = sorted(p.name.split("__")[0] for p in tmp_path.glob("*.npz"))
    assert saved == ["cartpole-mass"] * 4 + ["cartpole-mass-4experts"] * 4


@pytest.mark.parametrize("study", ["sensitivity", "targets"])
def test_a_crashed_run_is_named_and_no_study_is_written(study, tmp_path, no_plots, monkeypatch):
    def crash(spec, *demonstrations):
        if spec["method"] == "smmotil" and spec["seed"] == 1:
            raise ArithmeticError("no reward")
        return real(spec, *demonstrations)
    real = runs.run
    monkeypatch.setattr(runs, "run", crash)
    call = {"sensitivity": lambda sw: studies.run_sensitivity(["pendulum-length"], ["default"], sw),
            "targets": lambda sw: studies.run_targets(["pendulum-length"], sw)}[study]
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError, match=r"smmotil', 1\).*ArithmeticError\('no reward"):
            call(prepare.Sweep(2, executor=ex, results_dir=tmp_path, config=TINY,
                               expert_sets=SETS, progress=quiet))
    assert not list(tmp_path.glob("*.json")) and no_plots == []


@pytest.mark.slow
def test_make_animations_writes_the_experts_agents_and_imitation_gifs(tmp_path):
    image = pytest.importorskip("PIL.Image", reason="Pillow (a matplotlib dependency) reads GIFs")
    short = {"pendulum-length": experts.random_expert_set("pendulum-length", steps=6)}
    config = dataclasses.replace(TINY, episodes=1, final_window=1, moving_window=1,
                                 dqn=dq.DQNConfig(max_steps=6, learning_starts=10**6),
                                 scotil_exact_pool=True)
    lines = []
    written = studies.make_animations(tmp_path, ["pendulum-length"], config=config,
                                      progress=lines.append, expert_sets=short)
    assert set(written) == {tmp_path / f"{kind}_pendulum-length.gif"
                            for kind in ("experts", "agents", "imitation")}
    for path, frames in written.items():
        with image.open(path) as gif:
            assert gif.format == "GIF" and gif.n_frames == frames >= 1
    assert sum("greedy return" in line for line in lines) == 2
