"""Tests of experiment/runs.py, figure3.py and prepare.py: what each run reads (its key) and computes, one
run, the sweep of Figure 3 (saved, summarised, reused, recomputed, crashed), the checks."""

import concurrent.futures
import dataclasses
import fcntl
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

import dqn_numpy as dq
import envs
import smmotil
from experiment import experts, figure3, figures, prepare, runs, sweep


TINY = runs.ExperimentConfig(episodes=3, final_window=2, moving_window=2, bootstrap_samples=200)
SETS = {s: experts.random_expert_set(s, steps=60) for s in ("pendulum-length", "cartpole-length")}


class CountingExecutor(concurrent.futures.ThreadPoolExecutor):
    """Any Executor works; this one also records which runs it is asked to compute."""

    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        spec = args[1][0]  # submit(call, fn, (spec, demonstrations)): the run's spec
        self.submitted.append((spec["group"], spec["method"], spec["seed"]))
        return super().submit(fn, *args, **kwargs)


def quiet(line):
    pass


@pytest.fixture(autouse=True)
def plots(monkeypatch):
    """The figures are test_figures.py's: here they are recorded, not drawn (fast)."""
    calls = []
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: calls.append(folder))
    return calls


def sweep_of(folder, executor="threads", methods=("scotil", "smmotil", "random"), config=TINY,
             seeds=2, progress=quiet, expert_sets=SETS):
    """A sweep of pendulum-length on `executor` (None: the default process pool)."""
    if executor == "threads":
        with CountingExecutor() as ex:
            return sweep_of(folder, ex, methods, config, seeds, progress, expert_sets)
    return figure3.run_experiment(["pendulum-length"], list(methods), prepare.Sweep(
        seeds, executor=executor, results_dir=folder, config=config, expert_sets=expert_sets,
        progress=progress))


def raises_naming(error, name, shown):
    """pytest.raises(error) whose message names the argument `name` and the value `shown`."""
    return pytest.raises(error, match=rf"\b{re.escape(name)}\b.*{re.escape(shown)}")


# --- The sweep: every run saved, the summary written, runs reused or recomputed ---------
def test_a_tiny_experiment_saves_every_run_and_summarises_smmotil_minus_scotil(tmp_path, plots):
    learning = dataclasses.replace(TINY, dqn=dq.DQNConfig(learning_starts=20, batch_size=8))
    with CountingExecutor() as ex:  # learning from the first episode: the two methods differ
        summary = figure3.run_experiment(["pendulum-length"], ["scotil", "smmotil", "random"],
                                         prepare.Sweep(2, executor=ex, results_dir=tmp_path,
                                                       figures_dir=tmp_path / "f", config=learning,
                                                       expert_sets=SETS, progress=quiet))
    expected = sorted([("pendulum-length", m, s) for m in runs.METHODS for s in (0, 1)]
                      + [("Pendulum", "random", s) for s in (0, 1)])
    assert sorted(ex.submitted) == expected
    assert sorted(p.name.rsplit("__", 1)[0] for p in tmp_path.glob("*.npz")) == sorted(
        f"{g}__{m}__seed{s:03d}" for g, m, s in expected)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary)) == json.loads((tmp_path / "f/summary.json").read_text())
    assert on_disk["code"] == sweep.code_digests(runs.code_files("smmotil"))
    assert on_disk["computed_runs"] == 6 and on_disk["failures"] == []
    assert plots == [tmp_path / "f"] and not list(tmp_path.glob(f".*{sweep.TMP_SUFFIX}"))
    entry = summary["settings"]["pendulum-length"]
    assert entry["env"] == "Pendulum" and entry["methods"].keys() == {"scotil", "smmotil", "random"}
    saved = {m: [np.load(p)["return"] for p in sorted(tmp_path.glob(f"pendulum-length__{m}__*"))]
             for m in runs.METHODS}
    for kind, score in (("final", lambda r: np.mean(r[-2:])), ("whole_run", np.mean)):
        means = {m: np.mean([score(r) for r in saved[m]]) for m in runs.METHODS}
        assert entry["methods"]["scotil"][f"{kind}_mean"] == pytest.approx(means["scotil"], rel=1e-12)
        test = entry["smmotil_minus_scotil" + ("" if kind == "final" else "_whole_run")]
        assert means["smmotil"] != means["scotil"]  # so that the sign is seen
        assert test["difference"] == pytest.approx(means["smmotil"] - means["scotil"], rel=1e-12)


def test_run_task_saves_the_arrays_make_task_declares_and_the_greedy_episodes_of_the_agent(tmp_path):
    tasks = {method: runs.make_task(group, method, 0, TINY, SETS.get(group)) for group, method in (
        ("pendulum-length", "smmotil"), ("Pendulum", "constant"), ("Pendulum", "random"))}
    with CountingExecutor() as ex:
        saved, _, _ = sweep.run_tasks(tasks, tmp_path, ex, progress=quiet)
        assert sweep.run_tasks(tasks, tmp_path, ex, progress=quiet)[2] == 0  # each saved run fits
    assert all(set(task.arrays) <= set(saved[m]) for m, task in tasks.items())
    assert saved["random"]["length"].dtype == np.int64 and saved["random"]["return"].shape == (3,)
    spec = tasks["smmotil"].spec  # the final agent (the same run again), from the fixed starts
    agent = runs.run(spec, SETS["pendulum-length"].states)[1]
    env = envs.make(spec["env"], **spec["params"])
    episodes = [dq.rollout(env, agent.greedy_action, s)[0] for s in runs.GREEDY_SEEDS]
    assert saved["smmotil"]["greedy_lengths"].tolist() == [len(e) for e in episodes] == [200] * 3
    assert np.array_equal(saved["smmotil"]["greedy_states"], np.concatenate(episodes))


def rewrite(change):
    """A damage: `change` applied to a saved run's arrays (the other damages: test_sweep.py)."""
    def damage(path):
        with np.load(path) as f:
            arrays = {k: np.array(f[k]) for k in f.files}
        change(arrays)
        np.savez(path, **arrays)
    return damage


@pytest.mark.parametrize("damage, reason", [
    (Path.unlink, None),  # missing: recomputed, with no reason to give
    (lambda path: path.write_bytes(b"not an npz"), "unreadable"),
    (rewrite(lambda h: h.pop("imitation_return")), "array 'imitation_return' is missing"),
    (rewrite(lambda h: h.update(length=h["length"][:-1])), "array 'length' has dtype int64 and shape (2,)"),
    (rewrite(lambda h: h.update(greedy_lengths=h["greedy_lengths"][:2])), "array 'greedy_lengths' has dtype"),
])
def test_a_rerun_reuses_the_saved_runs_and_recomputes_a_missing_or_damaged_one_saying_why(
        tmp_path, damage, reason):
    first = sweep_of(tmp_path, methods=("smmotil", "random"))
    with CountingExecutor() as ex:
        again = sweep_of(tmp_path, ex, methods=("smmotil", "random"))
    assert ex.submitted == [] and again["computed_runs"] == 0 and again["settings"] == first["settings"]
    path = next(tmp_path.glob("pendulum-length__smmotil__seed001__*.npz"))
    damage(path)
    lines = []
    with CountingExecutor() as ex:
        resumed = sweep_of(tmp_path, ex, methods=("smmotil", "random"), progress=lines.append)
    assert ex.submitted == [("pendulum-length", "smmotil", 1)]
    why = [line.split(": ", 1)[1] for line in lines if line.startswith("recomputing")]
    assert (why == []) if reason is None else (len(why) == 1 and why[0].startswith(reason)), lines
    assert resumed["settings"] == first["settings"]
    with np.load(path) as f:
        assert f["return"].dtype == np.float64 and np.all(np.isfinite(f["return"]))


@pytest.mark.parametrize("config, other_demos, recomputed", [
    ({"episodes": 4}, False, {("pendulum-length", "scotil", 0), ("Pendulum", "random", 0)}),
    ({}, True, {("pendulum-length", "scotil", 0)}),  # the controls read no demonstrations
    # the constant reward is an input of the constant control only; windows feed the summary
    ({"constant_reward": 0.9, "final_window": 1, "smmotil_part": "tuple"}, False, set()),
])
def test_a_rerun_recomputes_exactly_the_runs_whose_inputs_changed_and_keeps_the_old_ones(
        tmp_path, config, other_demos, recomputed):
    sweep_of(tmp_path, methods=("scotil", "random"), seeds=1)
    config = dataclasses.replace(TINY, **config)
    other = {"pendulum-length": experts.random_expert_set("pendulum-length", seed=1)}
    with CountingExecutor() as ex:
        summary = sweep_of(tmp_path, ex, ("scotil", "random"), config, 1,
                           expert_sets=other if other_demos else SETS)
    assert set(ex.submitted) == recomputed
    assert summary["config"] == sweep.canonical(dataclasses.asdict(config))
    with CountingExecutor() as ex:  # the first runs were not overwritten
        sweep_of(tmp_path, ex, methods=("scotil", "random"), seeds=1)
    assert ex.submitted == []


def test_serial_and_pooled_sweeps_give_the_same_summary(tmp_path):
    pooled = sweep_of(tmp_path / "pooled", None)  # the default process pool
    assert pooled["settings"] == sweep_of(tmp_path / "threads")["settings"]


def test_a_crashing_run_is_reported_and_does_not_lose_the_others(tmp_path, monkeypatch):
    def crash(spec, demonstrations=None):
        if spec["seed"] == 1:
            raise ArithmeticError("boom")
        return real(spec, demonstrations)
    real = runs.run_task
    monkeypatch.setattr(runs, "run_task", crash)
    with pytest.raises(RuntimeError, match=r"'Pendulum', 'random', 1"):
        sweep_of(tmp_path, methods=["random"])
    assert [p.name.split("__")[2] for p in tmp_path.glob("*.npz")] == ["seed000"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failures"][0][:3] == ["Pendulum", "random", 1] and "boom" in summary["failures"][0][3]
    assert summary["settings"]["pendulum-length"]["methods"]["random"]["n_seeds"] == 1


@pytest.mark.slow
def test_the_summary_only_fields_change_the_summary_and_no_run(tmp_path):
    config = dataclasses.replace(TINY, episodes=6, final_window=3, moving_window=3)
    base = sweep_of(tmp_path, None, config=config, seeds=3)
    for field, value in (("final_window", 2), ("moving_window", 2), ("bootstrap_samples", 300),
                         ("confidence", 0.8)):
        with CountingExecutor() as ex:
            other = sweep_of(tmp_path, ex, config=dataclasses.replace(config, **{field: value}), seeds=3)
        assert ex.submitted == [] and other["settings"] != base["settings"], field
    assert sweep_of(tmp_path, config=config, seeds=3)["settings"] == base["settings"]


# --- What each run reads: the spec, and so the cache key, follows exactly those fields --
PENDULUM_RUNS = {"scotil": "pendulum-length", "smmotil": "pendulum-length",
                 **{c: "Pendulum" for c in runs.CONTROLS}}
CARTPOLE_RUNS = {"scotil": "cartpole-length", "smmotil": "cartpole-length",
                 **{c: "CartPole" for c in runs.CONTROLS}}
ALL, OT, RANDOM = set(runs.RUN_KINDS), set(runs.METHODS), {"random"}
READERS = {  # field: (a value other than the default, the run kinds whose spec reads it)
    "episodes": (40, ALL), "n_directions": (5, OT), "reward_alpha": (2.0, OT), "reward_beta": (0.2, OT),
    "reward_transform": ("negative", OT), "smmotil_part": ("tuple", {"smmotil"}),
    "scotil_atoms": (50, {"scotil"}), "scotil_exact_pool": (True, {"scotil"}),
    "expert_weights": ("equal", {"scotil"}),  # "length": {"smmotil"} (test_each_expert_weighting_...)
    "constant_reward": (0.9, {"constant", "true_reward_matched"}),
    "pendulum_version": ("v1", "Pendulum"),  # every run on Pendulum, none on CartPole
    "moving_window": (5, set()), "final_window": (5, set()), "bootstrap_samples": (100, set()),
    "confidence": (0.9, set()), "dqn": (dq.DQNConfig(lr=2e-3), ALL - RANDOM),
}


def keys(config, kinds):
    """Per run kind: its spec as canonical JSON and the file its result is saved to."""
    out = {}
    for method, group in kinds.items():
        task = runs.make_task(group, method, 0, config, SETS.get(group))
        assert task.spec == runs.run_spec(group, method, 0, config, SETS.get(group))
        out[method] = (json.dumps(sweep.canonical(task.spec), sort_keys=True),
                       sweep.result_file("r", task))
    return out


def test_every_config_field_is_listed_with_the_runs_that_read_it():
    assert set(READERS) == {f.name for f in dataclasses.fields(runs.ExperimentConfig)}


@pytest.mark.parametrize("field", list(READERS))
def test_a_field_changes_the_spec_and_cache_key_of_exactly_the_runs_that_read_it(field):
    value, readers = READERS[field]
    base = runs.ExperimentConfig()
    changed = dataclasses.replace(base, **{field: value})
    assert getattr(changed, field) != getattr(base, field)
    for kinds, env_name in ((PENDULUM_RUNS, "Pendulum"), (CARTPOLE_RUNS, "CartPole")):
        before, after = keys(base, kinds), keys(changed, kinds)
        expected = (ALL if readers == env_name else set()) if isinstance(readers, str) else readers
        assert {m for m in kinds if before[m][0] != after[m][0]} == expected, env_name
        assert {m for m in kinds if before[m][1] != after[m][1]} == expected, env_name


@pytest.mark.parametrize("a, b", [
    (runs.ExperimentConfig(reward_alpha=1), runs.ExperimentConfig(reward_alpha=1.0)),
    (runs.ExperimentConfig(dqn=dq.DQNConfig(lr=0.001)), runs.ExperimentConfig(dqn=dq.DQNConfig(lr=1e-3))),
    (runs.ExperimentConfig(n_directions=np.int64(50)), runs.ExperimentConfig()),
    # the DQN fields that each run sets itself (seed, no greedy checkpoints)
    *[(runs.ExperimentConfig(dqn=d), runs.ExperimentConfig()) for d in (
        dq.DQNConfig(), dq.DQNConfig(seed=7), dq.DQNConfig(eval_every=3, keep_best=True))],
])
def test_configs_equal_in_what_the_runs_read_have_one_cache_key(a, b):
    assert keys(a, PENDULUM_RUNS) == keys(b, PENDULUM_RUNS)


def test_a_run_is_keyed_by_its_seed_group_and_demonstrations():
    demos = SETS["pendulum-length"]
    files = {sweep.result_file("r", runs.make_task(group, "scotil", seed, TINY, d)) for group, seed, d in [
        ("pendulum-length", 0, demos), ("pendulum-length", 1, demos),
        ("pendulum-mass", 0, dataclasses.replace(demos, setting="pendulum-mass")),
        ("pendulum-length", 0, experts.random_expert_set("pendulum-length", 10, 1))]}
    assert len(files) == 4


@pytest.mark.parametrize("method", runs.RUN_KINDS)
def test_a_runs_key_carries_the_code_digest_of_each_file_it_executes_and_no_other(method):
    task = runs.make_task(PENDULUM_RUNS[method], method, 0, TINY, SETS.get(PENDULUM_RUNS[method]))
    modules = (runs, envs, dq) + ((smmotil,) if method in runs.METHODS else ())  # controls: no OT
    assert sorted(Path(p).resolve() for p in runs.code_files(method)) == sorted(
        Path(m.__file__).resolve() for m in modules)
    assert task.code == sweep.code_digests(runs.code_files(method))


# --- Every choice reaches its run: what the run computes changes with it, and only with it
def history(config, method, group):  # what the run computes
    demos = SETS.get(group) if method in runs.METHODS else None
    return runs.run(runs.run_spec(group, method, 0, config, demos), demos and demos.states)[0]


def same(a, b):
    return a.keys() == b.keys() and all(
        np.shape(a[k]) == np.shape(b[k]) and np.array_equal(a[k], b[k], equal_nan=True) for k in a)


CHANGES = {  # field: (a value other than the base's, the run kinds whose output must change)
    "episodes": (2, ALL), "n_directions": (2, OT), "reward_alpha": (2.0, OT), "reward_beta": (0.2, OT),
    "reward_transform": ("negative", OT), "smmotil_part": ("tuple", {"smmotil"}),
    "scotil_atoms": (7, {"scotil"}), "scotil_exact_pool": (True, {"scotil"}),
    "expert_weights": ("equal", {"scotil"}),  # equal lengths here: "length" changes no run's output
    # these two act through learning: their base runs learn from the 20th step on
    "constant_reward": (0.9, {"constant", "true_reward_matched"}),
    "dqn": (dq.DQNConfig(learning_starts=20, batch_size=8, lr=0.05), ALL - RANDOM),
}


@pytest.mark.parametrize("field", list(CHANGES))
def test_a_config_choice_changes_what_its_runs_compute_and_nothing_else(field):
    value, kinds = CHANGES[field]
    learns = field in ("constant_reward", "dqn")
    base = dataclasses.replace(TINY, episodes=1 + learns, final_window=1, moving_window=1,
                               dqn=dq.DQNConfig(learning_starts=20 if learns else 10**6, batch_size=8))
    changed = dataclasses.replace(base, **{field: value})
    for method, group in PENDULUM_RUNS.items():
        a, b = history(base, method, group), history(changed, method, group)
        assert same(a, history(base, method, group)), method  # left alone: the same
        assert same(a, b) == (method not in kinds), (field, method)


@pytest.mark.parametrize("weights, changed", [("length", {"smmotil"}), ("equal", {"scotil"}), (None, set())])
def test_each_expert_weighting_changes_the_spec_key_and_run_of_exactly_the_method_it_is_not_the_paper_weighting_of(
        weights, changed):
    assert len({len(x) for x in SETS["cartpole-length"].states}) > 1  # demonstrations of unequal lengths
    base = dataclasses.replace(TINY, episodes=1, final_window=1, moving_window=1, scotil_atoms=50,
                               dqn=dq.DQNConfig(learning_starts=10**6, batch_size=8))
    config = dataclasses.replace(base, expert_weights=weights)
    before, after = keys(base, CARTPOLE_RUNS), keys(config, CARTPOLE_RUNS)
    assert {m for m in CARTPOLE_RUNS if before[m] != after[m]} == changed
    for method in runs.METHODS:
        spec = runs.run_spec("cartpole-length", method, 0, config, SETS["cartpole-length"])
        assert spec["reward"].get("expert_weights") == (weights if method in changed else None)
        a, b = history(base, method, "cartpole-length"), history(config, method, "cartpole-length")
        assert same(a, b) == (method not in changed), method


def test_on_demonstrations_of_equal_lengths_smmotil_by_length_computes_the_paper_run_bit_for_bit():
    assert len({len(x) for x in SETS["pendulum-length"].states}) == 1
    base = dataclasses.replace(TINY, episodes=2, final_window=1, moving_window=1)
    by_length = dataclasses.replace(base, expert_weights="length")
    assert keys(base, {"smmotil": "pendulum-length"}) != keys(by_length, {"smmotil": "pendulum-length"})
    assert same(history(base, "smmotil", "pendulum-length"), history(by_length, "smmotil", "pendulum-length"))


@pytest.mark.parametrize("version", envs.PENDULUM_VERSIONS)
def test_the_pendulum_version_reaches_the_env_that_every_pendulum_run_steps(version):
    config = dataclasses.replace(TINY, pendulum_version=version)
    for kinds, expected in ((PENDULUM_RUNS, version), (CARTPOLE_RUNS, None)):
        for method, group in kinds.items():
            spec = runs.run_spec(group, method, 0, config, SETS.get(group))
            env = envs.make(spec["env"], **spec["params"])
            assert getattr(env, "version", None) == expected, (method, spec["params"])
    # and `run` steps the env of spec["params"]: at length 0.5 a swing reaches the speed
    # clip, where the two versions differ
    spec = runs.run_spec("Pendulum", "random", 0, config)
    short = {v: {**spec, "params": {**spec["params"], "length": 0.5, "version": v}}
             for v in envs.PENDULUM_VERSIONS}
    assert not same(runs.run(short["v0"])[0], runs.run(short["v1"])[0])


# --- One run -------------------------------------------------------------------------------
@pytest.mark.parametrize("play", [
    lambda seed: runs.imitate("smmotil", "cartpole-length", seed, TINY, SETS["cartpole-length"])[0],
    lambda seed: runs.control("random", "Pendulum", seed, TINY),  # uniformly random actions
])
def test_a_run_is_the_same_bit_for_bit_from_the_same_seed_and_differs_from_another(play):
    a, b, c = play(3), play(3), play(4)
    assert same(a, b) and a["length"].shape == (3,)
    assert not np.array_equal(a["return"], c["return"])


@pytest.mark.parametrize("method", runs.METHODS)
def test_rewards_in_replay_are_imitation_rewards_not_environment_rewards(method):
    config = dataclasses.replace(TINY, episodes=2)
    history, agent = runs.imitate(method, "pendulum-length", 0, config, SETS["pendulum-length"])
    stored = agent.buffer.stored()["reward"]
    assert len(stored) == int(history["length"].sum()) == 400
    # Pendulum's true reward is <= 0 on every step; the imitation rewards are in (0, alpha]
    assert np.all(history["return"] < 0)
    assert np.all((stored > 0) & (stored <= config.reward_alpha))
    # replay holds float32 (DQNConfig.dtype); the history sums the float64 rewards
    assert np.isclose(stored.sum(dtype=np.float64), history["imitation_return"].sum(), rtol=1e-6)


def test_matched_true_reward_control_on_cartpole_is_the_constant_control_exactly():
    config = dataclasses.replace(TINY, episodes=4, constant_reward=0.6,
                                 dqn=dq.DQNConfig(learning_starts=40))
    matched, constant, unscaled = (runs.control(kind, "CartPole", 1, config) for kind in (
        "true_reward_matched", "constant", "true_reward"))
    assert np.array_equal(matched["return"], constant["return"])
    assert np.array_equal(matched["loss"], constant["loss"], equal_nan=True)
    assert not np.array_equal(matched["loss"], unscaled["loss"], equal_nan=True)


# --- Checks before any work: a clear error naming the argument and the value given ---------
CARTPOLE_5 = experts.random_expert_set("cartpole-length", 5)
PENDULUM_5 = experts.random_expert_set("pendulum-length", 5)


@pytest.mark.parametrize("name, value, error, shown", [
    ("settings", ["pendulum-size"], ValueError, "'pendulum-size'"),
    ("settings", "pendulum-length", TypeError, "'pendulum-length'"),
    ("methods", ["gail"], ValueError, "'gail'"), ("methods", ["random"] * 2, ValueError, "['random', "),
    ("seeds", 0, ValueError, "0"), ("seeds", 2.0, TypeError, "2.0"), ("seeds", [1, -2], ValueError, "-2"),
    ("seeds", [0, 0, 1], ValueError, "[0, 0, 1]"), ("episodes", 2.5, TypeError, "2.5"),
    ("episodes", 1, ValueError, "(1)"),  # below the config's final_window
    ("seeds", 10**18, ValueError, "GiB of memory"), ("episodes", 10**12, ValueError, "GiB"),
    ("config", {"episodes": 3}, TypeError, "dict"), ("progress", None, TypeError, "None"),
    ("executor", "pool", TypeError, "str"), ("results_dir", None, TypeError, "NoneType"),
    ("results_dir", "/dev/null/r", ValueError, "/dev/null/r"),  # cannot be written
    ("figures_dir", 3, TypeError, "int"),
    ("expert_sets", {"pendulum-length": [np.zeros((3, 3))]}, TypeError, "list"),
    ("expert_sets", [1], TypeError, "list"), ("expert_sets", {}, ValueError, "'pendulum-length'"),
    ("expert_sets", {"pendulum-length": CARTPOLE_5}, ValueError, "'cartpole-length'"),
    ("expert_sets", {"pendulum-length": dataclasses.replace(CARTPOLE_5, setting="pendulum-length")},
     ValueError, "(5, 4)"),
    ("expert_sets", {"pendulum-length": dataclasses.replace(PENDULUM_5, states=PENDULUM_5.states[:4])},
     ValueError, "(5, 3)]"),
])
def test_run_experiment_refuses_bad_arguments_before_any_run(tmp_path, monkeypatch, name, value,
                                                             error, shown):
    monkeypatch.setattr(experts, "ensure_experts", lambda *a, **k: pytest.fail("experts before checks"))
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    args = {"settings": ["pendulum-length"], "methods": ["scotil" if name == "expert_sets" else "random"]}
    fields = {"seeds": 1, "results_dir": tmp_path, "config": TINY, "progress": quiet}
    if name in args:
        args[name] = value
    else:
        fields[name] = value
    with raises_naming(error, name, shown):
        figure3.run_experiment(**args, sweep_args=prepare.Sweep(**fields))
    assert not list(tmp_path.glob("*.npz")) and not (tmp_path / "summary.json").exists()


@pytest.mark.parametrize("config, episodes, final_window, windows", [
    (None, 5, None, (5, 5, 5)), (None, 400, None, (400, 30, 10)), (None, None, 7, (300, 7, 10)),
    (None, 20, 8, (20, 8, 10)), (runs.ExperimentConfig(final_window=40), 50, None, (50, 40, 10)),
    (TINY, 1, None, "final_window"), (None, 20, 21, "final_window"),  # chosen longer: refused
    (None, 20, 30, "final_window"),  # chosen, even at the default's value
    (runs.ExperimentConfig(moving_window=25), 20, None, "moving_window"),
])
def test_a_sweeps_default_windows_shorten_to_a_short_run_and_chosen_ones_do_not(
        config, episodes, final_window, windows):
    if isinstance(windows, str):
        with pytest.raises(ValueError, match=rf"^{windows} must be <= episodes"):
            prepare.sweep_config(config, episodes, final_window)
        return
    got = prepare.sweep_config(config, episodes, final_window)
    assert (got.episodes, got.final_window, got.moving_window) == windows


@pytest.mark.parametrize("episodes", [1, 5, 10, 29, 30, 31, 300])
def test_a_config_of_few_episodes_shortens_its_default_windows_as_a_sweep_does(episodes):
    config = runs.ExperimentConfig(episodes=episodes)
    assert (config.final_window, config.moving_window) == (min(30, episodes), min(10, episodes))
    assert config == prepare.sweep_config(None, episodes) == prepare.sweep_config(
        runs.ExperimentConfig(episodes=400), episodes)
    with raises_naming(ValueError, "final_window", f"got {episodes + 31}"):  # chosen: refused
        runs.ExperimentConfig(episodes=episodes, final_window=episodes + 31)


def test_a_runs_final_score_is_the_mean_of_its_last_final_window_episodes():
    history = {"return": np.arange(10.0), "imitation_return": np.arange(10.0) ** 2}
    config = runs.ExperimentConfig(episodes=10, final_window=3)
    assert runs.final_score(history, config) == 8.0                  # mean of 7, 8, 9
    assert runs.final_score(history, config, "imitation_return") == (49 + 64 + 81) / 3
    assert runs.final_note(config)(history) == "final return 8.0"


@pytest.mark.parametrize("value", [{"seeds": 1}, 3, figure3])
def test_run_experiment_takes_its_sweep_as_a_prepare_sweep_alone(tmp_path, monkeypatch, value):
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    with raises_naming(TypeError, "sweep_args", type(value).__name__):
        figure3.run_experiment(["pendulum-length"], ["random"], value)


def test_run_experiment_with_few_episodes_and_the_default_config_shortens_its_windows(tmp_path):
    summary = figure3.run_experiment(["pendulum-length"], ["random"], prepare.Sweep(
        1, episodes=5, results_dir=tmp_path, progress=quiet, workers=1))
    assert [summary["config"][k] for k in ("episodes", "final_window", "moving_window")] == [5] * 3


def test_a_sweep_hashes_the_code_once_per_kind_of_run_not_once_per_run(tmp_path, monkeypatch):
    hashed, real = [], sweep.code_digests
    monkeypatch.setattr(sweep, "code_digests", lambda paths: hashed.append(paths) or real(paths))
    sweep_of(tmp_path, seeds=3)  # 9 runs of 3 kinds, then the summary's record
    assert len(hashed) == 4


def test_a_busy_results_dir_is_refused_before_experts_are_trained(tmp_path, monkeypatch):
    monkeypatch.setattr(experts, "ensure_experts", lambda *a, **k: pytest.fail("experts trained"))
    fd = os.open(tmp_path / ".sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RuntimeError, match=re.escape(str(tmp_path))):
            sweep_of(tmp_path, methods=["scotil"], expert_sets=None)
    finally:
        os.close(fd)


@pytest.mark.parametrize("field, value, error", [
    ("scotil_exact_pool", "no", TypeError), ("scotil_exact_pool", 1, TypeError),
    ("episodes", 0, ValueError), ("episodes", True, TypeError), ("n_directions", 2.0, TypeError),
    ("n_directions", 0, ValueError), ("scotil_atoms", 0, ValueError), ("moving_window", 0, ValueError),
    ("moving_window", 301, ValueError), ("final_window", 0, ValueError),  # windows <= episodes
    ("final_window", 301, ValueError), ("bootstrap_samples", 0, ValueError),
    ("reward_beta", -1.0, ValueError), ("reward_beta", "1", TypeError), ("reward_alpha", 0.0, ValueError),
    ("reward_alpha", float("nan"), TypeError), ("constant_reward", float("inf"), TypeError),
    ("constant_reward", True, TypeError), ("reward_transform", "log", ValueError),
    ("smmotil_part", "all", ValueError), ("pendulum_version", "v2", ValueError),
    ("expert_weights", "paper", ValueError), ("expert_weights", 1, ValueError),
    ("confidence", 1.0, ValueError), ("confidence", 0.0, ValueError), ("dqn", {"lr": 1e-3}, TypeError),
])
def test_experiment_config_refuses_a_bad_field_naming_it_and_the_value(field, value, error):
    with raises_naming(error, field, "dict" if isinstance(value, dict) else repr(value)):
        runs.ExperimentConfig(**{field: value})


def test_experiment_config_refuses_equal_expert_weights_with_the_exact_pool_naming_both():
    with raises_naming(ValueError, "expert_weights", "scotil_exact_pool=True"):
        runs.ExperimentConfig(expert_weights="equal", scotil_exact_pool=True)
    assert runs.ExperimentConfig(expert_weights="length", scotil_exact_pool=True).scotil_exact_pool


def test_experiment_config_accepts_its_edge_values():
    c = runs.ExperimentConfig(episodes=1, final_window=1, moving_window=1, reward_beta=0.0,
                              confidence=0.5, bootstrap_samples=1)
    assert c.dqn_config(5).seed == 5 and c.dqn_config(5, lr=0.5).lr == 0.5
    assert runs.ExperimentConfig(dqn=dq.DQNConfig(lr=0.5)).dqn_config(1).lr == 0.5


@pytest.mark.parametrize("fn, args, error, name, shown", [
    (runs.imitate, ("gail", "pendulum-length", 0, TINY, PENDULUM_5), ValueError, "method", "'gail'"),
    (runs.imitate, ("scotil", "pendulum", 0, TINY, PENDULUM_5), ValueError, "setting", "'pendulum'"),
    (runs.imitate, ("scotil", "pendulum-length", -1, TINY, PENDULUM_5), ValueError, "seed", "-1"),
    (runs.imitate, ("scotil", "pendulum-length", 0, TINY, CARTPOLE_5), ValueError, "expert_sets",
     "'cartpole-length'"),
    (runs.control, ("gail", "Pendulum", 0, TINY), ValueError, "kind", "'gail'"),
    (runs.control, ("random", "Acrobot", 0, TINY), ValueError, "env_name", "'Acrobot'"),
    (runs.control, ("random", "Pendulum", 0.5, TINY), TypeError, "seed", "0.5"),
])
def test_the_run_functions_refuse_bad_arguments_naming_them(fn, args, error, name, shown):
    with raises_naming(error, name, shown):
        fn(*args)


@pytest.mark.slow
def test_a_dask_cluster_gives_the_local_pools_results_bit_for_bit(tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask's distributed runs the cluster")
    local = sweep_of(tmp_path / "local", None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = sweep_of(tmp_path / "dask", client.get_executor())
    assert remote["computed_runs"] == 6 and remote["settings"] == local["settings"]
    for path in sorted((tmp_path / "local").glob("*__seed*.npz")):
        with np.load(path) as a, np.load(tmp_path / "dask" / path.name) as b:
            assert all(np.array_equal(a[k], b[k]) for k in a.files if k != "seconds"), path.name
