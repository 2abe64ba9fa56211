"""Tests of experts.py, the Table 1 experts: the committed demonstrations replayed through
their own dynamics, the demonstration files (round trip, every kind of damage named with its
remedy), and training, saving, loading and regenerating a tiny expert set."""

import concurrent.futures
import dataclasses
import json

import numpy as np
import pytest

import envs
from experiment import experts


def quiet(line):
    pass


# ---------------------------------------------------------------------------------------
# The experts: the committed demonstrations, their files, training them
# ---------------------------------------------------------------------------------------
def test_cached_expert_demonstrations_load_and_match_table_1():
    for setting in experts.SETTINGS:
        expert_set = experts.load_experts(setting)
        assert [m["params"] for m in expert_set.meta] == list(experts.expert_params(setting))
        for s, m in zip(expert_set.states, expert_set.meta):
            assert len(s) == m["demo_length"] and m["demo_seed"] == experts.ExpertConfig.demo_seed


@pytest.mark.parametrize("setting", list(experts.SETTINGS))
def test_committed_demonstrations_are_trajectories_of_their_table_1_dynamics(setting):
    """Actions are not stored: at each step, exactly one discrete action reproduces the next
    state (to 1e-12) from the previous one, on the expert's own dynamics (Pendulum-v0)."""
    env_name = experts.SETTINGS[setting][0]
    for states, meta in zip(*(lambda e: (e.states, e.meta))(experts.load_experts(setting))):
        version = {"version": "v0"} if env_name == "Pendulum" else {}
        env = envs.make(env_name, **meta["params"], **version)
        env.reset(seed=meta["demo_seed"])
        total, ended = 0.0, False
        for t, target in enumerate(states):
            start = env.state
            found = []
            for a in range(env.n_actions):
                env.state = start
                obs, r, terminated, _, _ = env.step(a)
                if np.max(np.abs(np.asarray(obs) - target)) <= 1e-12:
                    found.append((a, r, terminated, env.state))
            assert found, (setting, meta["params"], t)
            _, r, ended, state = found[0]
            env.state = state
            total += r
            assert not ended or t == len(states) - 1  # CartPole ends where the demo ends
        assert total == pytest.approx(meta["demo_return"], abs=1e-9)
        assert ended or len(states) == 200


def _replays(states, params, demo_seed, version):
    """Whether some action at each step reproduces the demonstration on Pendulum `version`."""
    env = envs.make("Pendulum", **params, version=version)
    env.reset(seed=demo_seed)
    for target in states:
        start, found = env.state, None
        for a in range(env.n_actions):
            env.state = start
            if np.max(np.abs(env.step(a)[0] - target)) <= 1e-12:
                found = env.state
        if found is None:
            return False
        env.state = found
    return True


@pytest.mark.parametrize("setting", ["pendulum-length", "pendulum-mass"])
def test_pendulum_demonstrations_that_reach_the_speed_clip_are_v0_not_v1(setting):
    # v0 and v1 differ only once the speed clips (|theta_dot| = 8): those demos tell them apart
    expert_set = experts.load_experts(setting)
    clipped = [(s, m) for s, m in zip(expert_set.states, expert_set.meta)
               if np.max(np.abs(s[:, 2])) == 8.0]
    assert clipped
    for states, meta in clipped:
        assert _replays(states, meta["params"], meta["demo_seed"], "v0")
        assert not _replays(states, meta["params"], meta["demo_seed"], "v1")


def test_save_and_load_experts_round_trip(tmp_path):
    sets = experts.random_expert_set("cartpole-mass")
    experts.save_experts(sets, tmp_path)
    loaded = experts.load_experts("cartpole-mass", tmp_path)
    assert loaded.digest() == sets.digest() and loaded.meta == sets.meta
    assert all(np.array_equal(a, b) for a, b in zip(loaded.states, sets.states))
    assert [p.name for p in tmp_path.iterdir()] == ["experts_cartpole-mass.npz"]


def _damage(path, how):
    if how == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "not a zip":
        path.write_text("hello")
    else:
        with np.load(path) as f:
            arrays = {k: np.array(f[k]) for k in f.files}
        how(arrays)
        np.savez(path, **arrays)


@pytest.mark.parametrize("how", [
    "truncated", "empty", "not a zip",
    lambda a: a["states_2"].__setitem__((0, 0), np.nan),
    lambda a: a["states_2"].__setitem__((0, 0), np.inf),
    lambda a: a.update(states_0=a["states_0"][:, :3]),
    lambda a: a.update(states_0=a["states_0"].astype(np.float32)),
    lambda a: a.update(states_0=a["states_0"][:0]),
    lambda a: a.pop("states_4"),
    lambda a: a.update(extra=np.zeros(1)),
    lambda a: a.update(meta=np.array("{not json")),
    lambda a: a.update(meta=np.array(json.dumps({"setting": "cartpole-length", "experts": []}))),
], ids=["truncated", "empty", "not-a-zip", "nan", "inf", "dimension", "float32", "no-states",
        "missing-key", "extra-key", "bad-json", "other-setting"])
def test_a_damaged_demonstration_file_names_itself_and_the_remedy(tmp_path, how):
    experts.save_experts(experts.random_expert_set("cartpole-mass"), tmp_path)
    path = experts.expert_file("cartpole-mass", tmp_path)
    _damage(path, how)
    with pytest.raises(ValueError, match=r"--regenerate-experts") as info:
        experts.load_experts("cartpole-mass", tmp_path)
    assert str(path) in str(info.value)


def test_a_nan_in_a_demonstration_is_called_not_finite(tmp_path):
    experts.save_experts(experts.random_expert_set("cartpole-mass"), tmp_path)
    path = experts.expert_file("cartpole-mass", tmp_path)
    _damage(path, lambda a: a["states_1"].__setitem__((0, 0), np.nan))
    with pytest.raises(ValueError, match=r"\bstates_1\b.*not finite"):
        experts.load_experts("cartpole-mass", tmp_path)


def test_a_missing_demonstration_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        experts.load_experts("pendulum-mass", tmp_path)


TINY_EXPERTS = experts.ExpertConfig(episodes=2, seeds=(0,), eval_episodes=1)


def test_train_expert_records_a_greedy_demonstration_with_its_metadata():
    states, meta = experts.train_expert("CartPole", {"length": 0.5, "masscart": 1.0}, TINY_EXPERTS)
    assert states.ndim == 2 and states.shape[1] == 4 and len(states) == meta["demo_length"]
    assert meta["params"] == {"length": 0.5, "masscart": 1.0} and meta["train_seed"] == 0
    assert meta["demo_seed"] == 2021 and meta["train_episodes"] == 2
    again, meta2 = experts.train_expert("CartPole", {"length": 0.5, "masscart": 1.0}, TINY_EXPERTS)
    assert np.array_equal(states, again) and meta2["demo_return"] == meta["demo_return"]


def _recording_dqn(monkeypatch, returns_by_seed):
    """dqn_numpy.train and evaluate as experts.train_expert calls them, recorded; evaluate
    answers `returns_by_seed[seed of the agent]` so the test chooses the best seed."""
    trained, evaluated = [], []
    real_train = experts.dqn_numpy.train

    def train(env, config, episodes, eval_env=None):
        out = real_train(env, config, min(episodes, 2), eval_env=eval_env)
        trained.append({"env": env, "seed": config.seed, "episodes": episodes,
                        "eval_env": eval_env, "agent": out[1]})
        return out

    def evaluate(agent, env, episodes, seed):
        evaluated.append({"env": env, "episodes": episodes, "seed": seed})
        return np.array(returns_by_seed[next(t["seed"] for t in trained if t["agent"] is agent)])

    monkeypatch.setattr(experts.dqn_numpy, "train", train)
    monkeypatch.setattr(experts.dqn_numpy, "evaluate", evaluate)
    return trained, evaluated


@pytest.mark.parametrize("returns_by_seed, best", [
    ({0: [1.0, 3.0], 1: [5.0, 5.0]}, 1),     # the better evaluation wins
    ({0: [4.0, 4.0], 1: [4.0, 4.0]}, 0),     # a tie keeps the earlier seed
])
def test_train_expert_keeps_the_best_seed_on_the_configured_pendulum(monkeypatch,
                                                                     returns_by_seed, best):
    trained, evaluated = _recording_dqn(monkeypatch, returns_by_seed)
    params = {"length": 0.5, "mass": 1.0}
    config = experts.ExpertConfig(episodes=2, seeds=(0, 1), eval_episodes=2, demo_seed=11)
    states, meta = experts.train_expert("Pendulum", params, config)
    assert [t["seed"] for t in trained] == [0, 1] and {t["episodes"] for t in trained} == {2}
    for t in trained:  # trained on the paper's v0 dynamics, evaluated on a second such env
        assert (t["env"].version, t["env"].length, t["eval_env"].version) == ("v0", 0.5, "v0")
        assert t["eval_env"] is not t["env"] and t["eval_env"].length == 0.5
    assert [e["episodes"] for e in evaluated] == [2, 2]
    assert all(e["seed"] != config.demo_seed for e in evaluated)   # not the demo's episode
    agent = trained[best]["agent"]
    replay, ret = experts.dqn_numpy.rollout(envs.make("Pendulum", **params, version="v0"),
                                            agent.greedy_action, 11)
    np.testing.assert_array_equal(states, replay)
    seconds = meta.pop("seconds")
    assert 0 < seconds < 600
    assert meta == {"env": "Pendulum", "params": params, "train_seed": best,
                    "seeds_tried": [0, 1], "train_episodes": 2,
                    "eval_return_mean": float(np.mean(returns_by_seed[best])),
                    "eval_return_std": float(np.std(returns_by_seed[best])),
                    "demo_seed": 11, "demo_return": ret, "demo_length": len(replay)}


def test_train_expert_and_ensure_experts_default_to_expert_config(tmp_path, monkeypatch):
    trained, _ = _recording_dqn(monkeypatch, {0: [1.0], 1: [2.0]})
    experts.train_expert("CartPole", {"length": 0.5, "masscart": 1.0})
    assert [(t["seed"], t["episodes"]) for t in trained] == [(0, 400), (1, 400)]
    configs = []
    monkeypatch.setattr(experts, "train_expert", lambda e, p, c: configs.append(c) or 1 / 0)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError):
            experts.ensure_experts(["cartpole-mass"], executor=ex, data_dir=tmp_path,
                                   progress=quiet)
    assert configs == [experts.ExpertConfig()] * 5


def test_make_env_builds_the_parameters_and_the_pendulum_version():
    pend = experts._make_env("Pendulum", {"length": 0.5, "mass": 2.0}, "v0")
    assert (pend.version, pend.length, pend.mass) == ("v0", 0.5, 2.0)
    cart = experts._make_env("CartPole", {"length": 1.2, "masscart": 5.0})
    assert (cart.length, cart.masscart) == (1.2, 5.0)


def test_expert_config_takes_the_smallest_values():
    config = experts.ExpertConfig(episodes=1, eval_episodes=1, demo_seed=0, seeds=(0,))
    assert (config.episodes, config.demo_seed) == (1, 0)


def test_expert_set_digest_follows_every_value_of_the_demonstrations():
    a = experts.random_expert_set("pendulum-mass", steps=5)
    changed = [s.copy() for s in a.states]
    changed[3][2, 1] += 1e-12
    b = dataclasses.replace(a, states=tuple(changed))
    assert len(a.digest()) == 16 and a.digest() != b.digest()
    assert a.digest() == experts.random_expert_set("pendulum-mass", steps=5).digest()


def test_random_expert_set_is_seeded_and_capped_at_steps():
    a, b = (experts.random_expert_set("cartpole-length", steps=7, seed=s) for s in (3, 4))
    assert a.digest() == experts.random_expert_set("cartpole-length", steps=7, seed=3).digest()
    assert a.digest() != b.digest()
    assert all(1 <= len(s) <= 7 for s in a.states)
    assert [len(s) for s in experts.random_expert_set("pendulum-length", steps=7).states] == [7] * 5
    assert [len(s) for s in experts.random_expert_set("pendulum-mass", steps=1).states] == [1] * 5


def test_random_expert_set_plays_each_expert_on_its_own_dynamics():
    # the 0.001 kg cart falls within 3 steps whatever it does; the 1 kg agent's cart does not
    light = experts.random_expert_set("cartpole-mass", steps=40, seed=5).states[0]
    agent = experts.dqn_numpy.rollout(envs.make("CartPole", max_steps=40),
                                      lambda obs: 0, 5)[0]
    assert len(light) <= 3 < len(agent)


def test_ensure_experts_loads_every_cached_setting_without_training(monkeypatch):
    monkeypatch.setattr(experts, "train_expert", lambda *args: 1 / 0)
    loaded = experts.ensure_experts(list(experts.SETTINGS), progress=quiet)
    assert list(loaded) == list(experts.SETTINGS)
    assert all(loaded[s].digest() == experts.load_experts(s).digest() for s in loaded)


def test_ensure_experts_trains_on_a_pool_of_the_workers_asked_and_names_the_folder_on_a_stop(
        tmp_path, monkeypatch):
    sizes = []

    def pool(workers=None):
        sizes.append(workers)
        return concurrent.futures.ThreadPoolExecutor(workers)

    def stopped(env_name, params, config):
        raise KeyboardInterrupt
    monkeypatch.setattr(experts.sweep, "pool", pool)
    monkeypatch.setattr(experts, "train_expert", stopped)
    with pytest.raises(experts.sweep.Interrupted) as info:
        experts.ensure_experts(["cartpole-mass"], workers=1, data_dir=tmp_path, progress=quiet)
    assert sizes == [1] and str(tmp_path) in str(info.value)


def test_ensure_experts_trains_saves_loads_and_regenerates(tmp_path, monkeypatch):
    calls = []
    real = experts.train_expert

    def counting(env_name, params, config):
        calls.append(params)
        return real(env_name, params, config)

    monkeypatch.setattr(experts, "train_expert", counting)
    lines = []
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        first = experts.ensure_experts(["cartpole-mass"], executor=ex, data_dir=tmp_path,
                                  config=TINY_EXPERTS, progress=lines.append)
        assert len(calls) == 5 and sum(line.startswith("expert cartpole-mass") for line in lines) == 5
        assert experts.expert_file("cartpole-mass", tmp_path).exists()
        loaded = experts.ensure_experts(["cartpole-mass"], executor=ex, data_dir=tmp_path,
                                   config=TINY_EXPERTS, progress=lines.append)
        assert len(calls) == 5 and loaded["cartpole-mass"].digest() == first["cartpole-mass"].digest()
        assert loaded["cartpole-mass"].meta == first["cartpole-mass"].meta
        other = dataclasses.replace(TINY_EXPERTS, demo_seed=7)
        again = experts.ensure_experts(["cartpole-mass"], regenerate=True, executor=ex,
                                  data_dir=tmp_path, config=other, progress=lines.append)
    assert len(calls) == 10
    assert [m["demo_seed"] for m in again["cartpole-mass"].meta] == [7] * 5
    assert experts.load_experts("cartpole-mass", tmp_path).digest() == again["cartpole-mass"].digest()


def test_ensure_experts_reports_failed_trainings_and_saves_nothing(tmp_path, monkeypatch):
    def broken(env_name, params, config):
        raise ArithmeticError("no expert")

    monkeypatch.setattr(experts, "train_expert", broken)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        with pytest.raises(RuntimeError, match="expert trainings failed"):
            experts.ensure_experts(["pendulum-mass"], executor=ex, data_dir=tmp_path, progress=quiet)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("kwargs, error, name", [
    ({"episodes": 0}, ValueError, "episodes"),
    ({"eval_episodes": 0}, ValueError, "eval_episodes"),
    ({"demo_seed": -1}, ValueError, "demo_seed"),
    ({"demo_seed": 1.0}, TypeError, "demo_seed"),
    ({"seeds": [0, 1]}, TypeError, "seeds"),
    ({"seeds": ()}, TypeError, "seeds"),
    ({"seeds": (0, 0)}, ValueError, "seeds"),
    ({"seeds": (-1,)}, ValueError, "seeds"),
    ({"pendulum_version": "v3"}, ValueError, "pendulum_version"),
])
def test_expert_config_refuses_bad_fields_naming_them(kwargs, error, name):
    with pytest.raises(error, match=rf"\b{name}\b"):
        experts.ExpertConfig(**kwargs)


@pytest.mark.parametrize("call, error, name", [
    (lambda: experts.expert_params("pendulum"), ValueError, "setting"),
    (lambda: experts.load_experts("pendulum"), ValueError, "setting"),
    (lambda: experts.ensure_experts(["pendulum"]), ValueError, "settings"),
    (lambda: experts.ensure_experts(["pendulum-length"], regenerate="yes"), TypeError, "regenerate"),
    (lambda: experts.random_expert_set("pendulum"), ValueError, "setting"),
    (lambda: experts.random_expert_set("pendulum-mass", steps=0), ValueError, "steps"),
])
def test_the_expert_functions_refuse_bad_arguments_naming_them(call, error, name):
    with pytest.raises(error, match=rf"\b{name}\b"):
        call()
