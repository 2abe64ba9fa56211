"""Tests of reproduce.py, the experiment: configs and what each run reads, the experts and
their demonstrations, one run, the sweep of Figure 3 (saved, resumed, recomputed when its
inputs or its code change), the checks before any work, and the Dask path."""

import concurrent.futures
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dqn_numpy as dq
import experts
import figures
import reproduce as rp
import sweep

REPO = Path(__file__).resolve().parent
TINY = rp.ExperimentConfig(episodes=3, final_window=2, moving_window=2, bootstrap_samples=200)


class CountingExecutor(concurrent.futures.ThreadPoolExecutor):
    """Any Executor works; this one also records which runs it is asked to compute."""

    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        spec = args[1][0]  # submit(_call, fn, (spec, demonstrations)): the run's spec
        self.submitted.append((spec["group"], spec["method"], spec["seed"]))
        return super().submit(fn, *args, **kwargs)


def quiet(line):
    pass


@pytest.fixture
def plots(monkeypatch):
    """The figures are test_figures.py's: here they are recorded, not drawn (fast)."""
    calls = []
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: calls.append(folder))
    return calls


def sweep_of(tmp_path, executor, expert_sets, methods=("scotil", "smmotil", "random"),
             config=TINY, progress=quiet, seeds=2):
    return rp.run_experiment(["pendulum-length"], list(methods), seeds=seeds, executor=executor,
                             results_dir=tmp_path, config=config, expert_sets=expert_sets,
                             progress=progress)


def run_files(folder, pattern="*__seed*.npz"):
    return sorted(p.name for p in Path(folder).glob(pattern))


@pytest.fixture(scope="module")
def pendulum_sets():
    return {"pendulum-length": experts.random_expert_set("pendulum-length")}


# ---------------------------------------------------------------------------------------
# The sweep: every run saved, the summary written, runs reused or recomputed
# ---------------------------------------------------------------------------------------
def test_tiny_experiment_saves_every_run_and_the_summary(tmp_path, pendulum_sets, plots):
    with CountingExecutor() as ex:
        summary = sweep_of(tmp_path, ex, pendulum_sets)
    assert sorted(ex.submitted) == sorted(
        [("pendulum-length", m, s) for m in rp.METHODS for s in (0, 1)]
        + [("Pendulum", "random", s) for s in (0, 1)])
    assert [n.rsplit("__", 1)[0] for n in run_files(tmp_path)] == sorted(
        [f"pendulum-length__{m}__seed{s:03d}" for m in rp.METHODS for s in (0, 1)]
        + [f"Pendulum__random__seed{s:03d}" for s in (0, 1)])
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    assert on_disk["settings"]["pendulum-length"]["methods"].keys() == {"scotil", "smmotil", "random"}
    assert on_disk["code"] == sweep.source_digests(
        [REPO / f for f in ("reproduce.py", "experts.py", "smmotil.py", "envs.py", "dqn_numpy.py")])
    assert on_disk["computed_runs"] == 6 and on_disk["failures"] == []
    assert on_disk["config"]["episodes"] == 3.0
    assert plots == [tmp_path] and not list(tmp_path.glob("*.tmp"))
    entry = summary["settings"]["pendulum-length"]
    assert entry["env"] == "Pendulum"
    saved = [np.load(p)["return"] for p in sorted(tmp_path.glob("pendulum-length__scotil__*.npz"))]
    assert entry["methods"]["scotil"]["whole_run_mean"] == pytest.approx(
        np.mean([np.mean(r) for r in saved]), rel=1e-12)
    assert entry["methods"]["scotil"]["final_mean"] == pytest.approx(
        np.mean([np.mean(r[-2:]) for r in saved]), rel=1e-12)


def test_an_imitation_run_saves_its_final_agents_greedy_episodes_from_the_fixed_starts(
        pendulum_sets):
    spec = rp.run_spec("pendulum-length", "smmotil", 0, TINY, pendulum_sets["pendulum-length"])
    demos = pendulum_sets["pendulum-length"].states
    saved = rp.run_task(spec, demos)
    _, agent = rp.run(spec, demos)                   # the same run again: the same agent
    env = rp._make_env("Pendulum", spec["params"], "v0")
    episodes = [dq.rollout(env, agent.greedy_action, s)[0] for s in rp.GREEDY_SEEDS]
    assert saved["greedy_lengths"].tolist() == [len(e) for e in episodes] == [200] * 3
    assert np.array_equal(saved["greedy_states"], np.concatenate(episodes))
    assert saved["return"].dtype == np.float64 and saved["length"].dtype == np.int64


def test_the_figures_and_summary_go_to_figures_dir_too(tmp_path, pendulum_sets, plots):
    rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path / "r",
                      figures_dir=tmp_path / "f", config=TINY, progress=quiet)
    assert plots == [tmp_path / "f"]
    assert (tmp_path / "r" / "summary.json").read_text() == (tmp_path / "f" / "summary.json").read_text()


def test_resume_recomputes_only_missing_or_damaged_runs_and_says_why(tmp_path, pendulum_sets, plots):
    with CountingExecutor() as ex:
        first = sweep_of(tmp_path, ex, pendulum_sets)
    with CountingExecutor() as ex:
        again = sweep_of(tmp_path, ex, pendulum_sets)
    assert ex.submitted == [] and again["computed_runs"] == 0
    assert again["settings"] == first["settings"]
    next(tmp_path.glob("pendulum-length__smmotil__seed001__*.npz")).unlink()
    next(tmp_path.glob("pendulum-length__scotil__seed000__*.npz")).write_bytes(b"not an npz")
    lines = []
    with CountingExecutor() as ex:
        resumed = sweep_of(tmp_path, ex, pendulum_sets, progress=lines.append)
    assert sorted(ex.submitted) == [("pendulum-length", "scotil", 0),
                                    ("pendulum-length", "smmotil", 1)]
    assert any(line.startswith("recomputing pendulum-length__scotil__seed000: unreadable")
               for line in lines), lines
    assert resumed["settings"] == first["settings"]


@pytest.mark.parametrize("damage, reason", [
    (lambda h: h.pop("imitation_return"), "'imitation_return' is missing"),
    (lambda h: h.update(length=h["length"][:-1]), "'length' has dtype int64 and shape (2,)"),
    (lambda h: h.update(**{"return": h["return"].astype(np.float32)}), "'return' has dtype float32"),
    (lambda h: h["return"].__setitem__(0, np.nan), "'return' is not finite"),
    (lambda h: h.update(greedy_lengths=h["greedy_lengths"][:2]), "'greedy_lengths' has dtype"),
])
def test_saved_run_with_a_wrong_array_is_recomputed(tmp_path, pendulum_sets, plots, damage, reason):
    with CountingExecutor() as ex:
        first = sweep_of(tmp_path, ex, pendulum_sets, methods=("smmotil",), seeds=1)
    path = next(tmp_path.glob("pendulum-length__smmotil__seed000__*.npz"))
    with np.load(path) as f:
        history = {k: np.array(f[k]) for k in f.files}
    damage(history)
    np.savez(path, **history)
    lines = []
    with CountingExecutor() as ex:
        again = sweep_of(tmp_path, ex, pendulum_sets, methods=("smmotil",), seeds=1,
                         progress=lines.append)
    assert ex.submitted == [("pendulum-length", "smmotil", 0)]
    assert any(line.startswith("recomputing pendulum-length__smmotil__seed000: array " + reason)
               for line in lines), lines
    assert again["settings"] == first["settings"]
    with np.load(path) as f:
        assert f["return"].dtype == np.float64 and np.all(np.isfinite(f["return"]))


def test_saved_run_with_other_config_is_recomputed_and_both_are_kept(tmp_path, pendulum_sets, plots):
    with CountingExecutor() as ex:
        sweep_of(tmp_path, ex, pendulum_sets, methods=("scotil",))
    other = dataclasses.replace(TINY, episodes=4)
    with CountingExecutor() as ex:
        second = sweep_of(tmp_path, ex, pendulum_sets, methods=("scotil",), config=other)
    assert len(ex.submitted) == 2
    assert len(run_files(tmp_path)) == 4  # the 3-episode runs are not overwritten
    assert len(second["settings"]["pendulum-length"]["methods"]["scotil"]["curve_mean"]) == 4
    with CountingExecutor() as ex:
        sweep_of(tmp_path, ex, pendulum_sets, methods=("scotil",))
    assert ex.submitted == []


def test_other_demonstrations_recompute_the_imitation_runs_only(tmp_path, pendulum_sets, plots):
    with CountingExecutor() as ex:
        sweep_of(tmp_path, ex, pendulum_sets, methods=("scotil", "random"), seeds=1)
    other = {"pendulum-length": experts.random_expert_set("pendulum-length", seed=1)}
    with CountingExecutor() as ex:
        sweep_of(tmp_path, ex, other, methods=("scotil", "random"), seeds=1)
    assert ex.submitted == [("pendulum-length", "scotil", 0)]


def test_changing_only_other_runs_inputs_recomputes_nothing(tmp_path, pendulum_sets, plots):
    with CountingExecutor() as ex:
        sweep_of(tmp_path, ex, pendulum_sets, methods=("scotil", "random"))
    # the constant reward is an input of the constant control only; windows feed the summary
    other = dataclasses.replace(TINY, constant_reward=0.9, final_window=1, smmotil_part="tuple")
    with CountingExecutor() as ex:
        summary = sweep_of(tmp_path, ex, pendulum_sets, methods=("scotil", "random"), config=other)
    assert ex.submitted == [] and summary["config"]["final_window"] == 1.0


def test_serial_and_pooled_sweeps_give_the_same_summary(tmp_path, pendulum_sets, plots):
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as ex:
        serial = sweep_of(tmp_path / "serial", ex, pendulum_sets)
    pooled = sweep_of(tmp_path / "pooled", None, pendulum_sets)  # the default process pool
    assert pooled["settings"] == serial["settings"]


def test_a_crashing_run_is_reported_and_does_not_lose_the_others(tmp_path, monkeypatch, plots):
    def crash(spec, demonstrations=None):
        if spec["seed"] == 1:
            raise ArithmeticError("boom")
        return real(spec, demonstrations)

    real = rp.run_task
    monkeypatch.setattr(rp, "run_task", crash)
    with pytest.raises(RuntimeError, match=r"'Pendulum', 'random', 1"):
        rp.run_experiment(["pendulum-length"], ["random"], 2, executor=CountingExecutor(),
                          results_dir=tmp_path, config=TINY, progress=quiet)
    assert [n.split("__")[2] for n in run_files(tmp_path)] == ["seed000"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failures"][0][:3] == ["Pendulum", "random", 1]
    assert "boom" in summary["failures"][0][3]
    assert summary["settings"]["pendulum-length"]["methods"]["random"]["n_seeds"] == 1


# ---------------------------------------------------------------------------------------
# What each run reads: the spec, and so the cache key, follows exactly those fields
# ---------------------------------------------------------------------------------------
PENDULUM_RUNS = {"scotil": "pendulum-length", "smmotil": "pendulum-length",
                 **{c: "Pendulum" for c in rp.CONTROLS}}
CARTPOLE_RUNS = {"scotil": "cartpole-length", "smmotil": "cartpole-length",
                 **{c: "CartPole" for c in rp.CONTROLS}}
ALL = set(rp.RUN_KINDS)
READERS = {  # field: (a value other than the default, the run kinds whose spec reads it)
    "episodes": (40, ALL),
    "n_directions": (5, {"scotil", "smmotil"}),
    "reward_alpha": (2.0, {"scotil", "smmotil"}),
    "reward_beta": (0.2, {"scotil", "smmotil"}),
    "reward_transform": ("negative", {"scotil", "smmotil"}),
    "smmotil_part": ("tuple", {"smmotil"}),
    "scotil_atoms": (50, {"scotil"}),
    "scotil_exact_pool": (True, {"scotil"}),
    "constant_reward": (0.9, {"constant", "true_reward_matched"}),
    "moving_window": (5, set()),
    "final_window": (5, set()),
    "pendulum_version": ("v1", "Pendulum"),  # every run on Pendulum, none on CartPole
    "bootstrap_samples": (100, set()),
    "confidence": (0.9, set()),
    "dqn": (dq.DQNConfig(lr=2e-3), ALL - {"random"}),
}
EXPERT_SETS = {s: experts.random_expert_set(s) for s in ("pendulum-length", "cartpole-length")}


def _keys(config, runs):
    out = {}
    for method, group in runs.items():
        demos = EXPERT_SETS[group] if method in rp.METHODS else None
        task = rp.make_task(group, method, 0, config, demos)
        assert task.spec == rp.run_spec(group, method, 0, config, demos)
        out[method] = (json.dumps(sweep.canonical(task.spec), sort_keys=True),
                       sweep.result_file("r", task))
    return out


def test_every_config_field_is_listed_with_the_runs_that_read_it():
    assert set(READERS) == {f.name for f in dataclasses.fields(rp.ExperimentConfig)}


@pytest.mark.parametrize("field", list(READERS))
def test_a_field_changes_the_spec_and_cache_key_of_exactly_the_runs_that_read_it(field):
    value, readers = READERS[field]
    base = rp.ExperimentConfig()
    changed = dataclasses.replace(base, **{field: value})
    assert getattr(changed, field) != getattr(base, field)
    for runs, env_name in ((PENDULUM_RUNS, "Pendulum"), (CARTPOLE_RUNS, "CartPole")):
        before, after = _keys(base, runs), _keys(changed, runs)
        expected = (ALL if readers == env_name else set()) if isinstance(readers, str) else readers
        differ = {m for m in runs if before[m][0] != after[m][0]}
        assert differ == expected, (env_name, differ)
        assert {m for m in runs if before[m][1] != after[m][1]} == expected


@pytest.mark.parametrize("dqn", [None, dq.DQNConfig(), dq.DQNConfig(seed=7),
                                 dq.DQNConfig(eval_every=3, keep_best=True)])
def test_dqn_fields_that_each_run_sets_itself_leave_every_key_alone(dqn):
    base = rp.ExperimentConfig()
    assert _keys(dataclasses.replace(base, dqn=dqn), PENDULUM_RUNS) == _keys(base, PENDULUM_RUNS)


@pytest.mark.parametrize("a, b", [
    (rp.ExperimentConfig(reward_alpha=1), rp.ExperimentConfig(reward_alpha=1.0)),
    (rp.ExperimentConfig(dqn=dq.DQNConfig(lr=0.001)), rp.ExperimentConfig(dqn=dq.DQNConfig(lr=1e-3))),
    (rp.ExperimentConfig(n_directions=np.int64(50)), rp.ExperimentConfig()),
])
def test_configs_equal_in_value_have_one_cache_key(a, b):
    assert _keys(a, PENDULUM_RUNS) == _keys(b, PENDULUM_RUNS)


def test_a_run_is_keyed_by_its_seed_group_and_demonstrations():
    config = rp.ExperimentConfig()
    demos = EXPERT_SETS["pendulum-length"]
    key = sweep.result_file("r", rp.make_task("pendulum-length", "scotil", 0, config, demos))
    assert key != sweep.result_file("r", rp.make_task("pendulum-length", "scotil", 1, config, demos))
    assert key != sweep.result_file("r", rp.make_task("pendulum-mass", "scotil", 0, config, dataclasses.replace(demos, setting="pendulum-mass")))
    assert key != sweep.result_file("r", rp.make_task("pendulum-length", "scotil", 0, config,
                                                      experts.random_expert_set("pendulum-length", 10, 1)))


def test_the_cache_key_carries_the_digest_of_each_file_a_run_executes():
    task = rp.make_task("Pendulum", "random", 0, TINY)
    assert set(task.code) == {"reproduce.py", "experts.py", "smmotil.py", "envs.py", "dqn_numpy.py"}
    assert task.code == sweep.source_digests([REPO / name for name in task.code])


# ---------------------------------------------------------------------------------------
# Every choice reaches its run: what the run computes changes with it, and only with it
# ---------------------------------------------------------------------------------------
NO_LEARNING = dq.DQNConfig(learning_starts=10**6)
FAST_LEARNING = dq.DQNConfig(learning_starts=20, batch_size=8)
CHOICE_SETS = {s: experts.random_expert_set(s, steps=60) for s in ("pendulum-length", "cartpole-length")}


def _history(config, method, group):
    """What the run computes: its whole history, and the Pendulum version of its env."""
    demos = CHOICE_SETS.get(group)
    spec = rp.run_spec(group, method, 0, config, demos if method in rp.METHODS else None)
    history, _ = rp.run(spec, demos.states if method in rp.METHODS else None)
    return history


def _same(a, b):
    return a.keys() == b.keys() and all(
        np.shape(a[k]) == np.shape(b[k]) and np.array_equal(a[k], b[k], equal_nan=True) for k in a)


CHANGES = [  # (field, value, base dqn and episodes, the run kinds whose output must change)
    ("episodes", 2, (NO_LEARNING, 1), ALL),
    ("n_directions", 2, (NO_LEARNING, 1), {"scotil", "smmotil"}),
    ("reward_alpha", 2.0, (NO_LEARNING, 1), {"scotil", "smmotil"}),
    ("reward_beta", 0.2, (NO_LEARNING, 1), {"scotil", "smmotil"}),
    ("reward_transform", "negative", (NO_LEARNING, 1), {"scotil", "smmotil"}),
    ("smmotil_part", "tuple", (NO_LEARNING, 1), {"smmotil"}),
    ("scotil_atoms", 7, (NO_LEARNING, 1), {"scotil"}),
    ("scotil_exact_pool", True, (NO_LEARNING, 1), {"scotil"}),
    ("constant_reward", 0.9, (FAST_LEARNING, 2), {"constant", "true_reward_matched"}),
    ("dqn", dq.DQNConfig(learning_starts=20, batch_size=8, lr=0.05), (FAST_LEARNING, 2),
     ALL - {"random"}),
]


@pytest.mark.parametrize("field, value, base, kinds", CHANGES)
def test_a_config_choice_changes_what_its_runs_compute_and_nothing_else(field, value, base, kinds):
    dqn, episodes = base
    base = dataclasses.replace(TINY, episodes=episodes, final_window=1, moving_window=1, dqn=dqn)
    changed = dataclasses.replace(base, **{field: value})
    for method, group in PENDULUM_RUNS.items():
        a, b = _history(base, method, group), _history(changed, method, group)
        assert _same(a, _history(base, method, group)), method  # left alone: the same
        assert _same(a, b) == (method not in kinds), (field, method)


def test_the_pendulum_version_reaches_every_pendulum_runs_env(monkeypatch):
    made = []
    real = rp._make_env

    def recording(env_name, params, pendulum_version=None):
        env = real(env_name, params, pendulum_version)
        made.append(getattr(env, "version", None))
        return env

    monkeypatch.setattr(rp, "_make_env", recording)
    config = dataclasses.replace(TINY, episodes=1, final_window=1, moving_window=1,
                                 dqn=NO_LEARNING)
    for version in ("v0", "v1"):
        for method, group in PENDULUM_RUNS.items():
            made.clear()
            _history(dataclasses.replace(config, pendulum_version=version), method, group)
            assert made == [version], (method, made)
    made.clear()
    _history(dataclasses.replace(config, pendulum_version="v1"), "random", "CartPole")
    assert made == [None]


@pytest.mark.slow
def test_the_summary_only_fields_change_the_summary_and_no_run(tmp_path, pendulum_sets, plots):
    config = dataclasses.replace(TINY, episodes=6, final_window=3, moving_window=3)
    base = sweep_of(tmp_path, None, pendulum_sets, config=config, seeds=3)
    for field, value in (("final_window", 2), ("moving_window", 2), ("bootstrap_samples", 300),
                         ("confidence", 0.8)):
        with CountingExecutor() as ex:
            other = sweep_of(tmp_path, ex, pendulum_sets,
                             config=dataclasses.replace(config, **{field: value}), seeds=3)
        assert ex.submitted == [], field
        assert other["settings"] != base["settings"], field
    assert sweep_of(tmp_path, None, pendulum_sets, config=config, seeds=3)["settings"] == base["settings"]


# ---------------------------------------------------------------------------------------
# One run
# ---------------------------------------------------------------------------------------
def test_same_seed_gives_the_same_curve_bit_for_bit():
    sets = experts.random_expert_set("cartpole-length")
    a, _ = rp.imitate("smmotil", "cartpole-length", 3, TINY, sets)
    b, _ = rp.imitate("smmotil", "cartpole-length", 3, TINY, sets)
    c, _ = rp.imitate("smmotil", "cartpole-length", 4, TINY, sets)
    assert np.array_equal(a["return"], b["return"])
    assert np.array_equal(a["imitation_return"], b["imitation_return"])
    assert not np.array_equal(a["imitation_return"], c["imitation_return"])


@pytest.mark.parametrize("method", rp.METHODS)
def test_rewards_in_replay_are_imitation_rewards_not_environment_rewards(method, pendulum_sets):
    config = dataclasses.replace(TINY, episodes=2)
    history, agent = rp.imitate(method, "pendulum-length", 0, config,
                                pendulum_sets["pendulum-length"])
    stored = agent.buffer.stored()["reward"]
    assert len(stored) == int(history["length"].sum()) == 400
    # Pendulum's true reward is <= 0 on every step; the imitation rewards are in (0, alpha]
    assert np.all(history["return"] < 0)
    assert np.all((stored > 0) & (stored <= config.reward_alpha))
    # replay holds float32 (DQNConfig.dtype); the history sums the float64 rewards
    assert np.isclose(stored.sum(dtype=np.float64), history["imitation_return"].sum(), rtol=1e-6)


def test_run_task_saves_the_arrays_make_task_declares(tmp_path, pendulum_sets):
    demos = pendulum_sets["pendulum-length"]
    for group, method in (("pendulum-length", "smmotil"), ("Pendulum", "constant"),
                          ("Pendulum", "random")):
        task = rp.make_task(group, method, 0, TINY, demos if method in rp.METHODS else None)
        out = task.fn(*task.args)
        assert set(task.arrays) <= set(out)
        path = tmp_path / "x.npz"
        np.savez(path, **out, meta=np.array(json.dumps(sweep.canonical(
            {"name": task.name, "spec": task.spec, "code": task.code}))))
        assert sweep.load_result(path, task)[1] is None, method
    assert out["length"].dtype == np.int64 and out["return"].shape == (3,)


def test_matched_true_reward_control_on_cartpole_is_the_constant_control_exactly():
    config = dataclasses.replace(TINY, episodes=4, constant_reward=0.6,
                                 dqn=dq.DQNConfig(learning_starts=40))
    matched = rp.control("true_reward_matched", "CartPole", 1, config)
    constant = rp.control("constant", "CartPole", 1, config)
    unscaled = rp.control("true_reward", "CartPole", 1, config)
    assert np.array_equal(matched["return"], constant["return"])
    assert np.array_equal(matched["loss"], constant["loss"], equal_nan=True)
    assert not np.array_equal(matched["loss"], unscaled["loss"], equal_nan=True)


def test_the_random_control_plays_uniform_actions_reproducibly():
    a = rp.control("random", "Pendulum", 0, TINY)
    b = rp.control("random", "Pendulum", 0, TINY)
    assert np.array_equal(a["return"], b["return"]) and a["length"].tolist() == [200] * 3
    assert not np.array_equal(a["return"], rp.control("random", "Pendulum", 1, TINY)["return"])


# ---------------------------------------------------------------------------------------
# Checks before any work: a clear error naming the argument
# ---------------------------------------------------------------------------------------
BAD_SWEEP = [
    ({"settings": ["pendulum-size"]}, ValueError, "settings"),
    ({"settings": "pendulum-length"}, TypeError, "settings"),
    ({"methods": ["gail"]}, ValueError, "methods"),
    ({"methods": ["random", "random"]}, ValueError, "methods"),
    ({"seeds": 0}, ValueError, "seeds"),
    ({"seeds": 2.0}, TypeError, "seeds"),
    ({"seeds": [1, -2]}, ValueError, "seeds"),
    ({"seeds": [0, 0, 1]}, ValueError, "seeds"),
    ({"seeds": []}, ValueError, "seeds"),
    ({"episodes": 2.5}, TypeError, "episodes"),
    ({"episodes": 1}, ValueError, "final_window"),
    ({"config": {"episodes": 3}}, TypeError, "config"),
    ({"progress": None}, TypeError, "progress"),
    ({"executor": "pool"}, TypeError, "executor"),
    ({"results_dir": None}, TypeError, "results_dir"),
    ({"results_dir": 3}, TypeError, "results_dir"),
    ({"figures_dir": 3}, TypeError, "figures_dir"),
    ({"methods": ["scotil"], "expert_sets": {"pendulum-length": [np.zeros((3, 3))]}}, TypeError,
     "expert_sets"),
    ({"methods": ["scotil"], "expert_sets": [1]}, TypeError, "expert_sets"),
    ({"methods": ["scotil"], "expert_sets": {}}, ValueError, "expert_sets"),
    ({"methods": ["scotil"], "expert_sets": {"pendulum-length": experts.random_expert_set("cartpole-length", 5)}},
     ValueError, "expert_sets"),
    ({"methods": ["scotil"], "expert_sets": {"pendulum-length": dataclasses.replace(
        experts.random_expert_set("cartpole-length", 5), setting="pendulum-length")}}, ValueError, "expert_sets"),
    ({"methods": ["scotil"], "expert_sets": {"pendulum-length": dataclasses.replace(
        experts.random_expert_set("pendulum-length", 5), states=experts.random_expert_set("pendulum-length", 5).states[:4])}},
     ValueError, "expert_sets"),
]


@pytest.mark.parametrize("kwargs, error, name", BAD_SWEEP)
def test_run_experiment_refuses_bad_arguments_before_any_run(tmp_path, monkeypatch, kwargs, error, name):
    monkeypatch.setattr(rp, "ensure_experts", lambda *a, **k: pytest.fail("experts before checks"))
    monkeypatch.setattr(sweep, "run_tasks", lambda *a, **k: pytest.fail("runs before checks"))
    args = {"settings": ["pendulum-length"], "methods": ["random"], "seeds": 1,
            "results_dir": tmp_path, "config": TINY, "progress": quiet, **kwargs}
    with pytest.raises(error, match=rf"\b{name}\b"):
        rp.run_experiment(**args)
    assert not list(tmp_path.glob("*.npz")) and not (tmp_path / "summary.json").exists()


def test_run_experiment_refuses_an_unwritable_results_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match=r"\bresults_dir\b"):
        rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=blocker / "sub",
                          config=TINY, progress=quiet)


def test_a_busy_results_dir_is_refused_before_experts_are_trained(tmp_path, monkeypatch):
    import fcntl
    monkeypatch.setattr(rp, "ensure_experts", lambda *a, **k: pytest.fail("experts trained"))
    fd = os.open(tmp_path / ".sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RuntimeError, match=str(tmp_path)):
            rp.run_experiment(["pendulum-length"], ["scotil"], 1, results_dir=tmp_path,
                              config=TINY, progress=quiet)
    finally:
        os.close(fd)


@pytest.mark.parametrize("kwargs, error, name", [
    ({"scotil_exact_pool": "no"}, TypeError, "scotil_exact_pool"),
    ({"scotil_exact_pool": 1}, TypeError, "scotil_exact_pool"),
    ({"episodes": 5}, ValueError, "final_window"),
    ({"episodes": 8, "final_window": 5}, ValueError, "moving_window"),
    ({"episodes": 0}, ValueError, "episodes"),
    ({"episodes": True}, TypeError, "episodes"),
    ({"n_directions": 2.0}, TypeError, "n_directions"),
    ({"n_directions": 0}, ValueError, "n_directions"),
    ({"scotil_atoms": 0}, ValueError, "scotil_atoms"),
    ({"moving_window": 0}, ValueError, "moving_window"),
    ({"final_window": 0}, ValueError, "final_window"),
    ({"bootstrap_samples": 0}, ValueError, "bootstrap_samples"),
    ({"reward_beta": -1.0}, ValueError, "reward_beta"),
    ({"reward_beta": "1"}, TypeError, "reward_beta"),
    ({"reward_alpha": 0.0}, ValueError, "reward_alpha"),
    ({"reward_alpha": float("nan")}, TypeError, "reward_alpha"),
    ({"constant_reward": float("inf")}, TypeError, "constant_reward"),
    ({"constant_reward": True}, TypeError, "constant_reward"),
    ({"reward_transform": "log"}, ValueError, "reward_transform"),
    ({"smmotil_part": "all"}, ValueError, "smmotil_part"),
    ({"pendulum_version": "v2"}, ValueError, "pendulum_version"),
    ({"confidence": 1.0}, ValueError, "confidence"),
    ({"confidence": 0.0}, ValueError, "confidence"),
    ({"dqn": {"lr": 1e-3}}, TypeError, "dqn"),
])
def test_experiment_config_refuses_bad_fields_naming_them(kwargs, error, name):
    with pytest.raises(error, match=rf"\b{name}\b"):
        rp.ExperimentConfig(**kwargs)


def test_experiment_config_accepts_its_edge_values():
    c = rp.ExperimentConfig(episodes=1, final_window=1, moving_window=1, reward_beta=0.0,
                            confidence=0.5, bootstrap_samples=1)
    assert c.dqn_config(5).seed == 5 and c.dqn_config(5, lr=0.5).lr == 0.5
    assert rp.ExperimentConfig(dqn=dq.DQNConfig(lr=0.5)).dqn_config(1).lr == 0.5


@pytest.mark.parametrize("call, error, name", [
    (lambda: rp.imitate("gail", "pendulum-length", 0, TINY, EXPERT_SETS["pendulum-length"]), ValueError, "method"),
    (lambda: rp.imitate("scotil", "pendulum", 0, TINY, EXPERT_SETS["pendulum-length"]), ValueError, "setting"),
    (lambda: rp.imitate("scotil", "pendulum-length", -1, TINY, EXPERT_SETS["pendulum-length"]), ValueError, "seed"),
    (lambda: rp.imitate("scotil", "pendulum-length", 0, TINY, EXPERT_SETS["cartpole-length"]), ValueError, "expert_sets"),
    (lambda: rp.control("gail", "Pendulum", 0, TINY), ValueError, "kind"),
    (lambda: rp.control("random", "Acrobot", 0, TINY), ValueError, "env_name"),
    (lambda: rp.control("random", "Pendulum", 0.5, TINY), TypeError, "seed"),
])
def test_the_run_functions_refuse_bad_arguments_naming_them(call, error, name):
    with pytest.raises(error, match=rf"\b{name}\b"):
        call()


# ---------------------------------------------------------------------------------------
# Results follow the code: an edit in a copy of the repository recomputes the run
# ---------------------------------------------------------------------------------------
def copy_repository(folder):
    """The .py files and data/ of this repository in `folder` (a student's copy)."""
    folder.mkdir()
    for path in REPO.glob("*.py"):
        shutil.copy(path, folder)
    shutil.copytree(REPO / "data", folder / "data")
    return folder


@pytest.mark.slow
def test_an_edited_function_in_a_copy_recomputes_the_run_and_says_which_file(tmp_path):
    repo = copy_repository(tmp_path / "copy")
    results = tmp_path / "results"
    command = [sys.executable, str(repo / "reproduce.py"), "--settings", "pendulum-length",
               "--methods", "smmotil", "--seeds", "1", "--episodes", "3", "--workers", "1",
               "--results-dir", str(results)]
    env = {**os.environ, "PYTHONPATH": str(repo), "MPLBACKEND": "Agg"}

    def sweep_once():
        done = subprocess.run(command, cwd=repo, env=env, capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr
        summary = json.loads((results / "summary.json").read_text())
        return done.stdout, summary["settings"]["pendulum-length"]["methods"]["smmotil"]

    out, first = sweep_once()
    assert "1 runs: 0 already saved, 1 to compute" in out
    out, same = sweep_once()
    assert "1 runs: 1 already saved, 0 to compute" in out and same == first
    with open(repo / "smmotil.py", "a") as f:  # the student's edit: every reward is 0
        f.write("\n\ndef cost_to_reward(costs, n, alpha=REWARD_ALPHA, beta=REWARD_BETA, "
                "transform='exp'):\n    return np.zeros(len(costs))\n")
    out, edited = sweep_once()
    assert "recomputing pendulum-length__smmotil__seed000: smmotil.py changed" in out
    assert "1 runs: 0 already saved, 1 to compute" in out
    assert first["mean_imitation_reward_per_step"] > 0
    assert edited["mean_imitation_reward_per_step"] == 0.0
    assert len(list(results.glob("pendulum-length__smmotil__seed000__*.npz"))) == 2


# ---------------------------------------------------------------------------------------
# Scaling the sweep out: a Dask cluster's executor gives the local pool's results
# ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_dask_cluster_gives_the_local_pools_results_bit_for_bit(tmp_path, pendulum_sets, plots):
    distributed = pytest.importorskip("distributed", reason="Dask's distributed runs the cluster")
    local = sweep_of(tmp_path / "local", None, pendulum_sets)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = sweep_of(tmp_path / "dask", client.get_executor(), pendulum_sets)
    assert remote["computed_runs"] == 6
    assert remote["settings"] == local["settings"]
    for path in sorted((tmp_path / "local").glob("*__seed*.npz")):
        with np.load(path) as a, np.load(tmp_path / "dask" / path.name) as b:
            for k in a.files:
                if k != "seconds":
                    assert np.array_equal(a[k], b[k]), (path.name, k)
