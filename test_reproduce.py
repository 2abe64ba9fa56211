"""Tests of the experiment: saved runs, resume, locks, signals, statistics, command line."""

import concurrent.futures
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dqn_numpy as dq
import envs
import reproduce as rp

# =========================================================================================
# 4. reproduce.py: the experiment, its sweep, and what users do to it
# =========================================================================================
_RP_REPO = Path(__file__).resolve().parent


def _rp_random_expert_set(setting, steps=40, seed=0):
    """Short random-policy demonstrations of the five experts: fast stand-ins for tests."""
    rng = np.random.default_rng(seed)
    env_name, _ = rp.SETTINGS[setting]
    states, meta = [], []
    for params in rp.expert_params(setting):
        env = envs.make(env_name, max_steps=steps, **params)
        states.append(dq.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                                 int(rng.integers(1000)))[0])
        meta.append({"params": params})
    return rp.ExpertSet(setting, tuple(states), tuple(meta))


class _RpCountingExecutor(concurrent.futures.ThreadPoolExecutor):
    """Any Executor works; this one also records which runs it is asked to compute."""

    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        spec = args[1][0]  # submit(_call, fn, (spec, demonstrations)): the run's spec
        self.submitted.append((spec["group"], spec["method"], spec["seed"]))
        return super().submit(fn, *args, **kwargs)


_RP_TINY = rp.ExperimentConfig(episodes=3, final_window=2, moving_window=2,
                               bootstrap_samples=200)


def _rp_quiet(line):
    pass


def _rp_run(tmp_path, executor, expert_sets, methods=("scotil", "smmotil", "random"),
            config=_RP_TINY, progress=_rp_quiet):
    return rp.run_experiment(["pendulum-length"], list(methods), seeds=2, executor=executor,
                             results_dir=tmp_path, config=config, expert_sets=expert_sets,
                             progress=progress)


def _rp_files(folder, pattern="*__seed*.npz"):
    return sorted(p.name for p in Path(folder).glob(pattern))


def test_tiny_experiment_writes_every_run_summary_and_figures(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        summary = _rp_run(tmp_path, ex, sets)
    assert len(ex.submitted) == 6
    names = _rp_files(tmp_path)
    assert [n.rsplit("__", 1)[0] for n in names] == sorted(
        [f"pendulum-length__{m}__seed{s:03d}" for m in ("scotil", "smmotil") for s in (0, 1)]
        + [f"Pendulum__random__seed{s:03d}" for s in (0, 1)])
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["settings"]["pendulum-length"]["methods"].keys() == {"scotil", "smmotil", "random"}
    assert (tmp_path / "figure3.png").stat().st_size > 1000
    assert (tmp_path / "figure3_pendulum-length.png").stat().st_size > 1000
    assert not list(tmp_path.glob("*.tmp"))
    curve = summary["settings"]["pendulum-length"]["methods"]["smmotil"]["curve_mean"]
    assert len(curve) == _RP_TINY.episodes and np.all(np.isfinite(curve))
    entry = summary["settings"]["pendulum-length"]
    for key in ("smmotil_minus_scotil", "smmotil_minus_scotil_whole_run"):
        assert entry[key]["ci_low"] <= entry[key]["difference"] <= entry[key]["ci_high"]
    saved = [np.load(p)["return"] for p in sorted(tmp_path.glob("pendulum-length__scotil__*.npz"))]
    assert np.isclose(entry["methods"]["scotil"]["whole_run_mean"],
                      np.mean([np.mean(r) for r in saved]), rtol=1e-12)


def test_resume_recomputes_only_missing_or_damaged_runs_and_says_why(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        first = _rp_run(tmp_path, ex, sets)
    with _RpCountingExecutor() as ex:
        again = _rp_run(tmp_path, ex, sets)
    assert ex.submitted == []
    assert again["settings"] == first["settings"]
    smmotil_1 = next(tmp_path.glob("pendulum-length__smmotil__seed001__*.npz"))
    scotil_0 = next(tmp_path.glob("pendulum-length__scotil__seed000__*.npz"))
    smmotil_1.unlink()
    scotil_0.write_bytes(b"not an npz file")
    lines = []
    with _RpCountingExecutor() as ex:
        resumed = _rp_run(tmp_path, ex, sets, progress=lines.append)
    assert sorted(ex.submitted) == [("pendulum-length", "scotil", 0),
                                    ("pendulum-length", "smmotil", 1)]
    assert any(scotil_0.name in line and "unreadable" in line for line in lines)
    assert resumed["settings"] == first["settings"]


@pytest.mark.parametrize("damage, reason", [
    (lambda h: h.pop("imitation_return"), "'imitation_return' is missing"),
    (lambda h: h.update(length=h["length"][:-1]), "'length' has dtype int64 and shape"),
    (lambda h: h.update(**{"return": h["return"].astype(np.int64)}), "'return' has dtype int64"),
    (lambda h: h["return"].__setitem__(0, np.nan), "'return' is not finite"),
    (lambda h: h.update(seconds=np.array([1.0, 2.0])), "'seconds' has dtype float64 and shape (2,)"),
])
def test_saved_run_missing_or_misshapen_arrays_is_recomputed(tmp_path, damage, reason):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        first = _rp_run(tmp_path, ex, sets, methods=("smmotil",))
    path = next(tmp_path.glob("pendulum-length__smmotil__seed000__*.npz"))
    with np.load(path) as f:
        history = {k: np.array(f[k]) for k in f.files}
    damage(history)
    np.savez(path, **history)
    lines = []
    with _RpCountingExecutor() as ex:
        again = _rp_run(tmp_path, ex, sets, methods=("smmotil",), progress=lines.append)
    assert ex.submitted == [("pendulum-length", "smmotil", 0)]
    assert any(path.name in line and reason in line for line in lines), lines
    assert again["settings"] == first["settings"]


def test_saved_run_with_other_config_is_recomputed_and_both_are_kept(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil",))
    other = dataclasses.replace(_RP_TINY, episodes=4)
    with _RpCountingExecutor() as ex:
        second = _rp_run(tmp_path, ex, sets, methods=("scotil",), config=other)
    assert len(ex.submitted) == 2
    assert len(_rp_files(tmp_path)) == 4  # the 3-episode runs are not overwritten
    assert len(second["settings"]["pendulum-length"]["methods"]["scotil"]["curve_mean"]) == 4
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil",))
    assert ex.submitted == []


def test_changing_only_other_runs_inputs_recomputes_nothing(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil", "random"))
    # the constant reward is an input of the constant control only; windows feed the summary
    other = dataclasses.replace(_RP_TINY, constant_reward=0.9, final_window=1)
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil", "random"), config=other)
    assert ex.submitted == []


@pytest.mark.parametrize("a, b", [
    (rp.ExperimentConfig(reward_alpha=1), rp.ExperimentConfig(reward_alpha=1.0)),
    (rp.ExperimentConfig(dqn=None), rp.ExperimentConfig(dqn=dq.DQNConfig())),
    (rp.ExperimentConfig(dqn=dq.DQNConfig(seed=7)), rp.ExperimentConfig()),
    (rp.ExperimentConfig(dqn=dq.DQNConfig(lr=0.001)), rp.ExperimentConfig(dqn=dq.DQNConfig(lr=1e-3))),
])
def test_configs_equal_in_value_have_one_digest(a, b):
    assert rp.config_digest(a) == rp.config_digest(b)
    assert rp.config_digest(a, "scotil") == rp.config_digest(b, "scotil")


def test_configs_that_differ_have_different_digests():
    base = rp.ExperimentConfig()
    assert rp.config_digest(base) != rp.config_digest(dataclasses.replace(base, reward_beta=2.0))
    assert rp.config_digest(base) != rp.config_digest(
        dataclasses.replace(base, dqn=dq.DQNConfig(lr=2e-3)))
    # a field a run kind does not read leaves that kind's digest alone
    changed = dataclasses.replace(base, constant_reward=0.9)
    assert rp.config_digest(base, "scotil") == rp.config_digest(changed, "scotil")
    assert rp.config_digest(base, "constant") != rp.config_digest(changed, "constant")


def test_same_seed_gives_the_same_curve_bit_for_bit():
    sets = _rp_random_expert_set("cartpole-length")
    a = rp.run_single("cartpole-length", "smmotil", 3, _RP_TINY, sets)
    b = rp.run_single("cartpole-length", "smmotil", 3, _RP_TINY, sets)
    assert np.array_equal(a["return"], b["return"])
    assert np.array_equal(a["imitation_return"], b["imitation_return"])


def test_serial_and_pooled_sweeps_give_the_same_summary(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as ex:
        serial = _rp_run(tmp_path / "serial", ex, sets)
    pooled = _rp_run(tmp_path / "pooled", None, sets)  # the default process pool
    assert pooled["settings"] == serial["settings"]


@pytest.mark.parametrize("method", rp.METHODS)
def test_rewards_in_replay_are_imitation_rewards_not_environment_rewards(method):
    sets = _rp_random_expert_set("pendulum-length")
    config = dataclasses.replace(_RP_TINY, episodes=2)
    history, agent = rp.imitate(method, "pendulum-length", 0, config, sets)
    stored = agent.buffer.stored()["reward"]
    assert len(stored) == int(history["length"].sum()) == 400
    # Pendulum's true reward is <= 0 on every step; the imitation rewards are in (0, alpha]
    assert np.all(history["return"] < 0)
    assert np.all((stored > 0) & (stored <= config.reward_alpha))
    # replay holds float32 (DQNConfig.dtype); the history sums the float64 rewards
    assert np.isclose(stored.sum(dtype=np.float64), history["imitation_return"].sum(), rtol=1e-6)


def test_a_crashing_run_is_reported_and_does_not_lose_the_others(tmp_path):
    bad = _rp_random_expert_set("pendulum-length")
    bad = rp.ExpertSet(bad.setting, (bad.states[0][:, :2],) + bad.states[1:], bad.meta)
    with pytest.raises(RuntimeError, match=r"pendulum-length', 'scotil', 0"):
        _rp_run(tmp_path, _RpCountingExecutor(), {"pendulum-length": bad},
                methods=("scotil", "random"))
    assert len(list(tmp_path.glob("Pendulum__random__seed*.npz"))) == 2


def test_cached_expert_demonstrations_load_and_match_table_1():
    for setting in rp.SETTINGS:
        expert_set = rp.load_experts(setting)
        assert [m["params"] for m in expert_set.meta] == list(rp.expert_params(setting))
        for s, m in zip(expert_set.states, expert_set.meta):
            assert len(s) == m["demo_length"]


def test_demonstration_file_with_wrong_dimension_is_rejected(tmp_path):
    sets = _rp_random_expert_set("cartpole-mass")
    rp.save_experts(sets, tmp_path)
    assert rp.load_experts("cartpole-mass", tmp_path).digest() == sets.digest()
    broken = rp.ExpertSet(sets.setting, (sets.states[0][:, :3],) + sets.states[1:], sets.meta)
    rp.save_experts(broken, tmp_path)
    with pytest.raises(ValueError, match=r"states_0 must have shape \(T >= 1, 4\)"):
        rp.load_experts("cartpole-mass", tmp_path)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")

    def half_then_fail(f):
        f.write(b"new, half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        rp._atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


# ---------------------------------------------------------------------------------------
# One sweep per results dir
# ---------------------------------------------------------------------------------------
def test_second_sweep_in_the_same_results_dir_is_refused_naming_dir_and_holder(tmp_path):
    with rp._sweep_lock(tmp_path, _rp_quiet):
        with pytest.raises(RuntimeError, match=rf"process {os.getpid()}\) is running in {tmp_path}"):
            rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path,
                              config=_RP_TINY, progress=_rp_quiet)
    rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path,
                      config=_RP_TINY, progress=_rp_quiet)  # released: runs


def test_lock_left_by_a_dead_process_is_taken_over_and_says_so(tmp_path):
    (tmp_path / ".sweep.lock").write_text("999999")
    (tmp_path / "x.npz.123.tmp").write_bytes(b"half a file")
    lines = []
    rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path,
                      config=_RP_TINY, progress=lines.append)
    assert any("taking over the lock" in line and "999999" in line for line in lines)
    assert not list(tmp_path.glob("*.tmp"))
    assert (tmp_path / ".sweep.lock").read_text() == ""


# ---------------------------------------------------------------------------------------
# Bad input: a clear error naming the argument, expected and given
# ---------------------------------------------------------------------------------------
_RP_BAD = [
    ({"settings": ["pendulum-size"]}, ValueError, r"settings must be one of .*got 'pendulum-size'"),
    ({"settings": "pendulum-length"}, TypeError, r"settings must be a list of names .*got 'pendulum-length'"),
    ({"methods": ["gail"]}, ValueError, r"methods must be one of .*got 'gail'"),
    ({"methods": ["random", "random"]}, ValueError, r"methods must be non-empty and without repeats"),
    ({"seeds": 0}, ValueError, r"seeds must be an int >= 1, got 0"),
    ({"seeds": 2.0}, TypeError, r"seeds must be an int >= 1 or a list of distinct ints >= 0, got 2.0 \(float\)"),
    ({"seeds": [1, -2]}, ValueError, r"seeds must be an int >= 0, got -2"),
    ({"seeds": [0, 0, 1]}, ValueError, r"seeds must be non-empty and without repeats .*\[0, 0, 1\]"),
    ({"seeds": []}, ValueError, r"seeds must be non-empty"),
    ({"episodes": 2.5}, TypeError, r"episodes must be an int >= 1, got 2.5 \(float\)"),
    ({"episodes": 1}, ValueError, r"final_window must be <= episodes \(1\), got 2"),
    ({"config": {"episodes": 3}}, TypeError, r"config must be an ExperimentConfig or None, got dict"),
    ({"progress": None}, TypeError, r"progress must be a callable .*got None"),
    ({"executor": "pool"}, TypeError, r"executor must be a concurrent.futures.Executor or None, got str"),
    ({"methods": ["scotil"], "expert_sets": {"pendulum-length": [np.zeros((3, 3))]}}, TypeError,
     r"expert_sets\['pendulum-length'\] must be an ExpertSet, got list"),
    ({"methods": ["scotil"], "expert_sets": [1]}, TypeError, r"expert_sets must be a dict"),
    ({"methods": ["scotil"], "expert_sets": {}}, ValueError, r"expert_sets has no demonstrations for 'pendulum-length'"),
]


@pytest.mark.parametrize("kwargs, error, match", _RP_BAD)
def test_run_experiment_rejects_bad_arguments_naming_them(tmp_path, kwargs, error, match):
    args = {"settings": ["pendulum-length"], "methods": ["random"], "seeds": 1,
            "results_dir": tmp_path, "config": _RP_TINY, "progress": _rp_quiet, **kwargs}
    with pytest.raises(error, match=match):
        rp.run_experiment(**args)
    assert not list(tmp_path.glob("*.npz"))


@pytest.mark.parametrize("kwargs, error, match", [
    ({"scotil_exact_pool": "no"}, TypeError, r"scotil_exact_pool must be a bool, got 'no'"),
    ({"scotil_exact_pool": 1}, TypeError, r"scotil_exact_pool must be a bool, got 1"),
    ({"episodes": 5}, ValueError, r"final_window must be <= episodes \(5\), got 30"),
    ({"episodes": 0}, ValueError, r"episodes must be an int >= 1, got 0"),
    ({"n_directions": 2.0}, TypeError, r"n_directions must be an int >= 1, got 2.0"),
    ({"reward_beta": -1.0}, ValueError, r"reward_beta >= 0"),
    ({"reward_alpha": float("nan")}, TypeError, r"reward_alpha must be a finite real number"),
    ({"reward_transform": "log"}, ValueError, r"reward_transform must be one of \['exp', 'negative'\], got 'log'"),
    ({"smmotil_part": "all"}, ValueError, r"smmotil_part must be one of"),
    ({"pendulum_version": "v2"}, ValueError, r"pendulum_version must be one of"),
    ({"confidence": 1.0}, ValueError, r"confidence must be in \(0, 1\), got 1.0"),
    ({"dqn": {"lr": 1e-3}}, TypeError, r"dqn must be a dqn_numpy.DQNConfig or None, got dict"),
])
def test_experiment_config_rejects_bad_fields_naming_them(kwargs, error, match):
    with pytest.raises(error, match=match):
        rp.ExperimentConfig(**kwargs)


def test_run_experiment_rejects_unwritable_results_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="results_dir .* cannot be written"):
        rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=blocker / "sub",
                          config=_RP_TINY, progress=_rp_quiet)


# ---------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------
def test_cli_rejects_bad_option_values_as_usage_errors(capsys):
    with pytest.raises(SystemExit) as exit_info:
        rp.main(["--seeds", "0", "--methods", "random"])
    assert exit_info.value.code == 2
    assert "seeds must be an int >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--seed", "3"], ["--setting", "pendulum-length"],
                                  ["--quic"]])
def test_cli_takes_no_abbreviated_options(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        rp.main(argv)
    assert exit_info.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_only_the_full_default_jobs_write_the_committed_figures():
    everything = (list(rp.SETTINGS), list(rp.RUN_KINDS))
    assert rp.cli_paths("figure3", 10, 300, *everything) == (rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert rp.cli_paths("quick", 3, 100, *everything) == (rp.RESULTS_DIR / "quick",) * 2
    assert rp.cli_paths("sensitivity", 6, 300, list(rp.SETTINGS), list(rp.SENSITIVITY)) == (
        rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert rp.cli_paths("sensitivity", 2, 300, list(rp.SETTINGS), list(rp.SENSITIVITY))[1] \
        != rp.FIGURES_DIR
    small = rp.cli_paths("figure3", 1, 30, ["pendulum-length"], ["random"])
    assert small[0] == small[1] and small[0].parent == rp.RESULTS_DIR
    assert small[0].name.startswith("custom-")
    assert small == rp.cli_paths("figure3", 1, 30, ["pendulum-length"], ["random"])  # resumable
    assert small != rp.cli_paths("figure3", 2, 30, ["pendulum-length"], ["random"])
    assert rp.cli_paths("figure3", 9, 300, *everything)[1] != rp.FIGURES_DIR
    assert rp.cli_paths("figure3", 1, 30, ["pendulum-length"], ["random"],
                        figures_dir="f")[1] == Path("f")


def test_small_cli_run_leaves_the_committed_figures_alone(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rp, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(rp, "FIGURES_DIR", tmp_path / "figures")
    code = rp.main(["--seeds", "1", "--episodes", "30", "--settings", "pendulum-length",
                    "--methods", "random", "--workers", "1"])
    assert code == 0
    assert not (tmp_path / "figures").exists()
    (custom,) = (tmp_path / "results").iterdir()
    assert (custom / "summary.json").exists() and (custom / "figure3.png").exists()
    assert str(custom / "summary.json") in capsys.readouterr().out


# ---------------------------------------------------------------------------------------
# Signals: real processes, each bounded to a few seconds
# ---------------------------------------------------------------------------------------
def _rp_group_members(pgid):
    """PIDs of live (non-zombie) processes in process group `pgid` (Linux /proc)."""
    members = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[2]) == pgid:
            members.append(int(pid))
    return members


def _rp_start_sweep(tmp_path):
    """A real CLI sweep (2 workers, runs of ~10 s each) in its own session, once it computes."""
    proc = subprocess.Popen(
        [sys.executable, "-u", str(_RP_REPO / "reproduce.py"), "--settings", "pendulum-length",
         "--methods", "scotil", "smmotil", "--seeds", "2", "--episodes", "300", "--workers", "2",
         "--results-dir", str(tmp_path)],
        start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    while "to compute" not in line:
        assert line, proc.stderr.read()
        line = proc.stdout.readline()
    deadline = time.monotonic() + 10
    while len(_rp_group_members(proc.pid)) < 3:  # the parent and its two workers
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.05)
    return proc


def _rp_wait_group_empty(pgid, seconds):
    deadline = time.monotonic() + seconds
    while _rp_group_members(pgid):
        if time.monotonic() > deadline:
            os.killpg(pgid, signal.SIGKILL)
            return False
        time.sleep(0.05)
    return True


_RP_LINUX = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                               reason="the signal tests read processes from Linux's /proc")


@_RP_LINUX
@pytest.mark.parametrize("signum, to_group, twice", [
    (signal.SIGINT, True, False),   # Ctrl-C in a terminal: the whole foreground group
    (signal.SIGINT, True, True),    # Ctrl-C twice
    (signal.SIGTERM, False, False),  # kill PID of the parent only
])
def test_signal_stops_the_sweep_within_5_s_with_one_line_and_no_worker_left(
        tmp_path, signum, to_group, twice):
    proc = _rp_start_sweep(tmp_path)
    start = time.monotonic()
    send = (lambda: os.killpg(proc.pid, signum)) if to_group else (lambda: proc.send_signal(signum))
    send()
    if twice:
        time.sleep(0.05)
        send()
    try:
        _, err = proc.communicate(timeout=5)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert time.monotonic() - start < 5
    # a second Ctrl-C during the interpreter's exit ends it by the signal itself (-2)
    assert proc.returncode in ((128 + signum, -signum) if twice else (128 + signum,))
    assert "Traceback" not in err
    if not twice:
        assert err.strip().count("\n") == 0, err
        assert f"0 of 4 runs are saved in {tmp_path}; run the same command again to resume" in err
    assert _rp_wait_group_empty(proc.pid, 3), "a worker outlived the stopped sweep"
    assert not list(tmp_path.glob("*.tmp"))


@_RP_LINUX
def test_workers_end_within_seconds_when_the_parent_is_killed(tmp_path):
    proc = _rp_start_sweep(tmp_path)
    proc.kill()  # SIGKILL: no handler runs in the parent
    proc.wait(timeout=5)
    assert _rp_wait_group_empty(proc.pid, 5), "a worker outlived its killed parent by > 5 s"


# ---------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------
def test_moving_average_is_the_trailing_mean():
    x = np.array([1.0, 3.0, 5.0, 7.0, 9.0])
    assert np.allclose(rp.moving_average(x, 3), [1.0, 2.0, 3.0, 5.0, 7.0])


def test_bootstrap_interval_covers_a_known_difference():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 0.1, 50), rng.normal(0.0, 0.1, 50)
    out = rp.bootstrap_difference(a, b, 2000, 0.95, np.random.default_rng(1))
    assert out["ci_low"] < out["difference"] < out["ci_high"]
    assert 0.9 < out["ci_low"] and out["ci_high"] < 1.1
    assert out["welch_t"] > 30 and 90 < out["welch_df"] < 99


def test_spread_ratio_interval_covers_the_true_ratio_of_synthetic_groups():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.0, 3.0, 400), rng.normal(5.0, 1.0, 400)
    out = rp.spread_ratio(a, b, 4000, 0.95, np.random.default_rng(1))
    assert out["ci_low"] < 3.0 < out["ci_high"] and out["ci_low"] > 2.5
    assert math.isclose(out["ratio"], a.std(ddof=1) / b.std(ddof=1), rel_tol=1e-12)
    same = rp.spread_ratio(b, rng.normal(0.0, 1.0, 400), 4000, 0.95, np.random.default_rng(1))
    assert same["ci_low"] < 1.0 < same["ci_high"]


def test_instability_is_the_mean_absolute_change_over_the_second_half():
    returns = np.r_[np.linspace(-1000, 0, 50), 10 * (-1.0) ** np.arange(50)]
    assert rp.instability(returns) == pytest.approx(20.0 * 49 / 49)
    assert rp.instability(np.full(8, 3.0)) == 0.0
    assert rp.instability([0.0, 100.0, 5.0, 5.0, 5.0, 6.0]) == pytest.approx(0.5)


def test_summary_tests_the_variance_claim_on_runs_with_known_spread():
    rng = np.random.default_rng(0)
    seeds, config = list(range(8)), dataclasses.replace(_RP_TINY, episodes=40, bootstrap_samples=2000)
    results = {}
    for s in seeds:  # SCOTIL: wide across seeds and jumpy; SMMOTIL: tight and smooth
        results["pendulum-length", "scotil", s] = {
            "return": rng.normal(0, 50) + 30 * (-1.0) ** np.arange(40),
            "imitation_return": np.ones(40), "length": np.full(40, 200)}
        results["pendulum-length", "smmotil", s] = {
            "return": rng.normal(0, 5) + np.zeros(40),
            "imitation_return": np.ones(40), "length": np.full(40, 200)}
    entry = rp.summarize(results, ["pendulum-length"], ["scotil", "smmotil"], seeds,
                         config)["settings"]["pendulum-length"]
    claim = entry["variance_claim"]
    assert claim["spread_ratio_scotil_over_smmotil"]["ci_low"] > 1.0
    assert claim["spread_ratio_scotil_over_smmotil"]["verdict"].startswith("SCOTIL more variable")
    jumps = claim["instability_scotil_minus_smmotil"]
    assert jumps["scotil_mean"] == pytest.approx(60.0) and jumps["smmotil_mean"] == 0.0
    assert jumps["verdict"].startswith("SCOTIL more variable")


def test_normaliser_is_the_better_true_reward_run():
    seeds, ep = [0, 1], 3
    base = {"imitation_return": np.ones(ep), "length": np.full(ep, 10)}
    results = {("CartPole", "random", s): {**base, "return": np.full(ep, 10.0)} for s in seeds}
    results.update({("CartPole", "true_reward", s): {**base, "return": np.full(ep, 110.0)}
                    for s in seeds})
    results.update({("CartPole", "true_reward_matched", s): {**base, "return": np.full(ep, 160.0)}
                    for s in seeds})
    results.update({("cartpole-length", "scotil", s): {**base, "return": np.full(ep, 85.0)}
                    for s in seeds})
    entry = rp.summarize(results, ["cartpole-length"],
                         ["scotil", "true_reward", "true_reward_matched", "random"], seeds,
                         _RP_TINY)["settings"]["cartpole-length"]
    assert entry["normaliser"] == "true_reward_matched"
    assert entry["methods"]["scotil"]["normalised_score"] == pytest.approx(0.5)
    assert entry["methods"]["true_reward"]["normalised_score"] == pytest.approx(2 / 3)


def test_matched_true_reward_control_on_cartpole_is_the_constant_control_exactly():
    config = dataclasses.replace(_RP_TINY, episodes=4, constant_reward=0.6,
                                 dqn=dq.DQNConfig(learning_starts=40))
    matched = rp.control("true_reward_matched", "CartPole", 1, config)
    constant = rp.control("constant", "CartPole", 1, config)
    unscaled = rp.control("true_reward", "CartPole", 1, config)
    assert np.array_equal(matched["return"], constant["return"])
    assert np.array_equal(matched["loss"], constant["loss"], equal_nan=True)
    assert not np.array_equal(matched["loss"], unscaled["loss"], equal_nan=True)


def test_tiny_sensitivity_study_writes_the_table_json_and_figure(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    config = dataclasses.replace(_RP_TINY, episodes=4)
    with _RpCountingExecutor() as ex:
        study = rp.run_sensitivity(["pendulum-length"], ["default", "beta=5", "imitation reward"],
                                   2, executor=ex, results_dir=tmp_path, config=config,
                                   expert_sets=sets, progress=_rp_quiet)
    assert len(ex.submitted) == 8  # default and beta=5, 2 methods, 2 seeds; the third reuses
    cells = study["cells"]["pendulum-length"]
    assert list(cells) == ["default", "beta=5", "imitation reward"]
    for t in cells.values():
        assert t["ci_low"] <= t["difference"] <= t["ci_high"]
    assert cells["default"]["difference"] != cells["imitation reward"]["difference"]
    on_disk = json.loads((tmp_path / "sensitivity.json").read_text())
    assert on_disk["cells"] == json.loads(json.dumps(study["cells"]))
    assert (tmp_path / "sensitivity.png").stat().st_size > 1000
    table = rp.format_sensitivity(study).splitlines()
    assert len(table) == 2 + 3 and table[2].startswith("| pendulum-length | default | ")
    with _RpCountingExecutor() as ex:  # resumable: nothing to compute the second time
        again = rp.run_sensitivity(["pendulum-length"], ["default", "beta=5", "imitation reward"],
                                   2, executor=ex, results_dir=tmp_path, config=config,
                                   expert_sets=sets, progress=_rp_quiet)
    assert ex.submitted == [] and again["cells"] == study["cells"]


def test_animation_writes_a_gif_with_one_frame_per_stride_that_opens(tmp_path):
    image = pytest.importorskip("PIL.Image", reason="Pillow (a matplotlib dependency) reads GIFs")
    rng = np.random.default_rng(0)
    long, short = rng.normal(size=(9, 4)), rng.normal(size=(3, 4))
    path = tmp_path / "cartpole.gif"
    n = rp.animate([long, short], "CartPole", [0.5, 1.0], ["a", "b"], path, stride=2)
    assert n == 5
    with image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 5
    angle = np.linspace(0, 2 * np.pi, 6)
    pendulum = np.c_[np.cos(angle), np.sin(angle), np.zeros(6)]
    assert rp.animate([pendulum], "Pendulum", [1.0], ["p"], tmp_path / "p.gif", stride=1) == 6
    assert not list(tmp_path.glob("*.tmp.gif"))


