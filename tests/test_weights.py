"""Tests of experiment/weights.py: the four targets (mixture or barycenter, weights by length or
equal) against smmotil's own quantities, and the study end to end on tiny runs."""

import concurrent.futures
import dataclasses
import json
import math
import re

import numpy as np
import pytest

import smmotil
from experiment import experts, figures, prepare, regime, runs, sweep, weights

TINY = runs.ExperimentConfig(episodes=3, final_window=2, moving_window=2, scotil_atoms=50,
                             bootstrap_samples=200)
SETS = {"pendulum-length": experts.random_expert_set("pendulum-length", steps=60)}
IDEAL = {"Pendulum": experts.random_expert_set("pendulum-length", steps=50, seed=3)}
CELLS = [regime.Cell("pendulum-length"), regime.Cell("pendulum-length", cut=8)]  # 60 x 5; 8, 60 x 4
CUT = regime.cell_experts(CELLS[1], SETS, {})
"""The demonstrations of the cut cell, the one whose lengths differ."""


def quiet(line):
    pass


def result_files(folder, config=TINY, seeds=(0, 1)):
    """The result file of each run of the cut cell: {(target, seed): path}."""
    return {(t, s): sweep.result_file(folder, runs.make_task(
        "pendulum-length", m, s, dataclasses.replace(config, expert_weights=by), CUT,
        name=CELLS[1].name)) for t, (m, by) in weights.TARGETS.items() for s in seeds}


@pytest.fixture
def no_plot(monkeypatch):
    calls = []
    monkeypatch.setattr(figures, "plot_weights", lambda study, folder: calls.append(folder))
    return calls


def _problem(seed=0, lengths=(2, 30, 17)):
    rng = np.random.default_rng(seed)
    demos = [rng.normal(size=(t, 3)) + p for p, t in enumerate(lengths)]
    return demos, rng.normal(size=(25, 3)), smmotil.sample_directions(20, 3, rng)


# --- the four targets --------------------------------------------------------------------
def test_the_paper_targets_are_smmotils_mixture_and_barycenters_by_their_own_functions():
    demos, x, theta = _problem()
    agent = (theta @ x.T, None)
    def to(target):
        return weights.sw2(agent, weights.projected(target, demos, theta))
    assert abs(to("mixture, by length") - smmotil.sliced_w2_squared(x, np.concatenate(demos), theta)) <= 1e-12
    assert abs(to("barycenter, equal") - smmotil.barycenter_w2_costs(x, demos, theta).sum()) <= 1e-12
    assert abs(to("barycenter, by length") - smmotil.barycenter_w2_costs(
        x, demos, theta, smmotil.length_weights(demos)).sum()) <= 1e-12


def test_the_equal_weight_mixture_is_the_pool_with_each_expert_repeated_to_a_common_length():
    demos, x, theta = _problem(1, (2, 6, 3))
    common = math.lcm(*(len(e) for e in demos))  # each expert's states repeated: mass 1/(P T_p)
    pool = np.concatenate([np.repeat(e, common // len(e), axis=0) for e in demos])
    got = weights.sw2((theta @ x.T, None), weights.projected("mixture, equal", demos, theta))
    assert abs(got - smmotil.sliced_w2_squared(x, pool, theta)) <= 1e-12


def test_with_equal_lengths_the_two_weightings_give_the_same_targets():
    demos, _, theta = _problem(2, (20, 20, 20))
    for geometry in ("mixture", "barycenter"):
        (a, wa), (b, wb) = (weights.projected(f"{geometry}, {w}", demos, theta)
                            for w in ("by length", "equal"))
        assert np.allclose(a, b, rtol=0, atol=1e-14) and np.allclose(wa, wb, rtol=0, atol=1e-16)
    sep = weights.separations(demos)
    assert sep["mixture, by length | mixture, equal"] <= 1e-12
    assert sep["barycenter, by length | barycenter, equal"] <= 1e-12
    assert sep["mixture, by length | barycenter, equal"] > 1e-3


def test_the_separation_of_the_paper_targets_is_the_regime_maps():
    demos, _, _ = _problem(3)
    sep = weights.separations(demos)
    assert abs(sep["mixture, by length | barycenter, equal"] - regime.separation(demos)) <= 1e-12
    assert len(sep) == 6 and min(sep.values()) > 0


def test_a_short_demonstration_weighs_less_by_length_than_equal():
    # expert 0 (2 states at 10) against 3 at 0: by length it is 2/5 of the mixture, equal 1/2
    demos = [np.full((2, 1), 10.0), np.zeros((3, 1))]
    theta = np.ones((1, 1))
    for target, share in (("mixture, by length", 0.4), ("mixture, equal", 0.5)):
        values, mass = weights.projected(target, demos, theta)
        assert abs(mass[values[0] == 10.0].sum() - share) <= 1e-15
    values, mass = weights.projected("barycenter, by length", demos, theta)
    assert np.allclose(values, 4.0) and abs(mass.sum() - 1) <= 1e-15  # 0.4·10 + 0.6·0
    assert np.allclose(weights.projected("barycenter, equal", demos, theta)[0], 5.0)


# --- the study ---------------------------------------------------------------------------
def _study(tmp_path, ex, config=TINY):
    return weights.run_weights(CELLS, prepare.Sweep(2, executor=ex, results_dir=tmp_path,
                                                    config=config, expert_sets=SETS,
                                                    progress=quiet), {}, IDEAL)


@pytest.mark.slow
def test_the_study_reuses_the_paper_runs_leaves_equal_lengths_out_and_reloads_to_the_same_numbers(
        tmp_path, no_plot):
    files = result_files(tmp_path)
    paper = {k: runs.make_task("pendulum-length", weights.TARGETS[k[0]][0], k[1], TINY, CUT,
                               name=CELLS[1].name)
             for k in files if k[0] in ("mixture, by length", "barycenter, equal")}
    with concurrent.futures.ThreadPoolExecutor(2) as ex:  # the regime map's runs of the cell
        sweep.run_tasks(paper, tmp_path, ex, None, quiet)
    before = {k: p.stat().st_mtime_ns for k, p in files.items() if p.exists()}
    assert set(before) == set(paper)  # the paper's two targets: the regime map's very files
    outs = []
    for _ in range(2):
        with concurrent.futures.ThreadPoolExecutor(2) as ex:
            outs.append(_study(tmp_path, ex))
    first, again = outs
    assert all(p.exists() for p in files.values()) and len(list(tmp_path.glob("*.npz"))) == 8
    assert all(files[k].stat().st_mtime_ns == t for k, t in before.items())  # reused, not rerun
    assert first["computed_runs"] == 4 and again["computed_runs"] == 0
    assert first["left_out"] == ["pendulum-length"] and list(first["cells"]) == ["pendulum-length-cut8"]
    assert json.dumps({**first, "computed_runs": 0, "seconds": 0}) == json.dumps(
        {**again, "seconds": 0})
    on_disk = json.loads((tmp_path / "weights.json").read_text())
    assert json.dumps(on_disk["cells"]) == json.dumps(first["cells"]) and no_plot == [tmp_path] * 2
    cell = first["cells"]["pendulum-length-cut8"]
    assert cell["demo_lengths"] == [8, 60, 60, 60, 60]
    saved = sweep.load_result(files["barycenter, equal", 1], paper["barycenter, equal", 1])[0]
    assert cell["final"]["barycenter, equal"][1] == np.mean(saved["return"][-2:])
    pair = cell["pairs"]["geometry, equal"]
    assert pair["difference"] == pytest.approx(np.mean(cell["final"]["barycenter, equal"])
                                               - np.mean(cell["final"]["mixture, equal"]))
    assert first["n_tests"] == 4 and set(cell["to_target"]) == set(weights.TARGETS)
    assert set(cell["ideal_to_target"]) == set(weights.TARGETS) and len(cell["to_ideal"]) == 4
    assert "pendulum-length-cut8 | [8, 60, 60, 60, 60] | geometry, equal |" in (
        weights.format_weights(first))


def test_each_weighting_reaches_only_its_method_and_the_paper_runs_keep_figure_3s_spec():
    for target, (method, by) in weights.TARGETS.items():
        spec = runs.run_spec("pendulum-length", method, 0,
                             dataclasses.replace(TINY, expert_weights=by), CUT)
        paper = runs.run_spec("pendulum-length", method, 0, TINY, CUT)
        assert (spec == paper) == (smmotil.PAPER_WEIGHTS[method] == by), target
        assert spec["reward"].get("expert_weights") in (None, by)


def test_a_failed_run_is_named_and_nothing_is_written(tmp_path, no_plot, monkeypatch):
    def crash(spec, *demonstrations):
        if spec["method"] == "smmotil" and spec["reward"].get("expert_weights") == "length":
            raise ArithmeticError("no reward")
        return real(spec, *demonstrations)
    real = runs.run
    monkeypatch.setattr(runs, "run", crash)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError, match=r"cut8', 'barycenter, by length', 0\).*ArithmeticError"):
            _study(tmp_path, ex, config=dataclasses.replace(TINY, episodes=1, final_window=1,
                                                              moving_window=1))
    assert not list(tmp_path.glob("*.json")) and no_plot == []


@pytest.mark.parametrize("cells, ideal_sets, seeds, error, shown", [
    (["pendulum-length"], IDEAL, 2, TypeError, r"\bcells\b.*'pendulum-length'"),
    (CELLS, {}, 2, ValueError, r"ideal_sets.*'Pendulum'"),
    (CELLS, IDEAL, 0, ValueError, r"\bseeds\b.*got 0")])
def test_run_weights_checks_its_arguments_before_any_run(tmp_path, monkeypatch, cells, ideal_sets,
                                                         seeds, error, shown):
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    plan = prepare.Sweep(seeds, results_dir=tmp_path, config=TINY, expert_sets=SETS, progress=quiet)
    with pytest.raises(error, match=shown):
        weights.run_weights(cells, plan, {}, ideal_sets)


def test_the_ideal_experts_are_trained_on_the_agents_dynamics_from_several_reset_seeds(tmp_path,
                                                                                      monkeypatch):
    seen = []

    def train(env_name, params, config):  # a 'trained' expert: no training, its demo seed noted
        seen.append((env_name, params, config.demo_seed))
        return np.full((3, 3), float(config.demo_seed)), {"params": params, "demo_length": 3,
                                                          "eval_return_mean": -1.0, "seconds": 1.0}
    monkeypatch.setattr(experts, "train_expert", train)
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        sets = experts.ensure_ideal(["Pendulum"], ex, data_dir=tmp_path, progress=quiet)
    agent = {"length": 1.0, "mass": 1.0}  # Table 1's agent
    assert sorted(seen) == [("Pendulum", agent, s) for s in experts.IDEAL_DEMO_SEEDS]
    assert [s[0, 0] for s in sets["Pendulum"].states] == list(experts.IDEAL_DEMO_SEEDS)
    assert [p.name for p in tmp_path.iterdir()] == ["experts_pendulum-ideal.npz"]
    again = experts.ensure_ideal(["Pendulum"], data_dir=tmp_path, progress=pytest.fail)
    assert again["Pendulum"].digest() == sets["Pendulum"].digest()  # loaded, nothing trained


@pytest.mark.slow
def test_the_weights_figure_draws_every_pair_and_target_of_every_cell(tmp_path):
    t = {"difference": 1.0, "ci_low": -1.0, "ci_high": 3.0, "holm_significant": False}
    r = {"mean": 0.5, "ci_low": 0.4, "ci_high": 0.6}
    cell = {"demo_lengths": [2, 200], "pairs": {p: t for p in weights.PAIRS},
            "ideal_to_target": {u: 0.3 for u in weights.TARGETS},
            "to_ideal": {u: r for u in weights.TARGETS}}
    study = {"cells": {"a": cell, "b": cell}, "confidence": 0.95,
             "pairs": {p: {"a": a, "b": b} for p, (a, b) in weights.PAIRS.items()}}
    fig = figures.plot_weights(study, tmp_path)
    top, middle, bottom = fig.axes
    assert len(top.lines) >= 8 and len(middle.lines) == 8 and len(bottom.containers) == 8
    assert (tmp_path / "weights.png").stat().st_size > 0


# --- the command line: python reproduce.py --weights --------------------------------------
def test_reproduce_weights_writes_where_the_regime_map_does_and_checks_its_size_before_any_file(
        tmp_path, monkeypatch, capsys):
    import reproduce
    every, kinds = list(experts.SETTINGS), list(runs.RUN_KINDS)
    assert reproduce.paths("weights", 10, 300, every, kinds) == (
        prepare.RESULTS_DIR / "full", prepare.FIGURES_DIR)  # the paper's corners: Figure 3's runs
    small = (2, 6, ["cartpole-mass"], kinds)
    assert reproduce.paths("weights", *small)[0] == reproduce.paths("regime", *small)[0]
    assert reproduce.RUNS_PER_SEED["weights"](every, kinds) == 4 * len(regime.CELLS)
    assert reproduce.RUNS_PER_SEED["weights"](["cartpole-mass"], kinds) == 4 * len(
        regime.cells_for(["cartpole-mass"]))
    monkeypatch.setattr(prepare, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(experts, "ensure_experts", lambda *a, **k: pytest.fail("experts first"))
    with pytest.raises(SystemExit) as info:
        reproduce.main(["--weights", "--seeds", "10000000"])
    assert info.value.code == 2 and re.search(r"--seeds and --episodes: 600,000,000 runs",
                                              capsys.readouterr().err)
    assert not list(tmp_path.iterdir())


# --- the README's answer -----------------------------------------------------------------
CITED = re.compile(r"([a-z0-9-]+) \(((?:weights, on the (?:mixture|barycenter))|(?:geometry, "
                   r"(?:by length|equal)))\): ([+−]\d+\.\d) \[([+−]\d+\.\d), ([+−]\d+\.\d)\]")
"""A number the README's weights answer cites: "<cell> (<pair>): <b − a> [<low>, <high>]",
each to one decimal with its sign (− for minus), as format_weights rounds them."""


def test_the_readme_weights_answer_is_the_committed_studys_number_for_number():
    """The README's paragraph "**Geometry or weights?**" cites pairs of targets as
    "<cell> (<pair>): <b − a> [<low>, <high>]" (CITED); each is read from figures/weights.json,
    and every pair that survives Holm is cited."""
    path = prepare.FIGURES_DIR / "weights.json"
    if not path.exists():
        pytest.skip("figures/weights.json is not committed yet: `python reproduce.py --weights` "
                    "writes it, then the README's paragraph cites it")
    study = json.loads(path.read_text())
    readme = (prepare.REPO_DIR / "README.md").read_text()
    assert "**Geometry or weights?**" in readme
    paragraph = readme.split("**Geometry or weights?**", 1)[1].split("\n\n", 1)[0].replace("\n", " ")
    cited = CITED.findall(paragraph)
    assert cited, "the paragraph cites no pair as <cell> (<pair>): <d> [<low>, <high>]"
    sign = lambda x: f"{x:+.1f}".replace("-", "−")  # noqa: E731
    for cell, pair, d, low, high in cited:
        t = study["cells"][cell]["pairs"][pair]
        assert (d, low, high) == (sign(t["difference"]), sign(t["ci_low"]), sign(t["ci_high"])), (
            cell, pair)
    held = {(c, p) for c, e in study["cells"].items() for p, t in e["pairs"].items()
            if t["holm_significant"]}
    assert held <= {(c, p) for c, p, *_ in cited}, held
