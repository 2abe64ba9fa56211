"""Tests of experiment/experts.py: the committed demonstrations replayed on their own dynamics,
the demonstration files, and training, saving, loading and regenerating a tiny expert set."""

import concurrent.futures
import dataclasses
import re

import numpy as np
import pytest

import envs
from experiment import experts

TINY_EXPERTS = experts.ExpertConfig(episodes=1, seeds=(0,), eval_episodes=1)  # the smallest


quiet = lambda line: None  # noqa: E731  (a progress callback that prints nothing)


def _raising(error):
    def train_expert(*args):
        raise error
    return train_expert


def _replay(env_name, states, meta, version="v0"):
    """(return, ended) of a demonstration replayed on its expert's dynamics (actions are not
    stored: some action must reproduce each next state to 1e-12), or None if none does."""
    env = envs.make(env_name, **meta["params"],
                    **({"version": version} if env_name == "Pendulum" else {}))
    env.reset(seed=meta["demo_seed"])
    total, ended = 0.0, False
    for target in states:
        start, found = env.state, None
        for a in range(env.n_actions):
            env.state = start
            obs, r, terminated, _, _ = env.step(a)
            if found is None and np.max(np.abs(np.asarray(obs) - target)) <= 1e-12:
                found = (r, terminated, env.state)
        if found is None or ended:
            return None
        r, ended, env.state = found
        total += r
    return total, ended


@pytest.mark.parametrize("setting", list(experts.SETTINGS))
def test_committed_demonstrations_are_trajectories_of_their_table_1_dynamics(setting):
    expert_set, env_name = experts.load_experts(setting), experts.SETTINGS[setting][0]
    assert [m["params"] for m in expert_set.meta] == list(experts.expert_params(setting))
    clipped = 0
    for states, meta in zip(expert_set.states, expert_set.meta):
        assert (len(states), meta["demo_seed"]) == (meta["demo_length"],
                                                    experts.ExpertConfig.demo_seed)
        replay = _replay(env_name, states, meta)  # on Pendulum-v0, the paper's
        assert replay is not None, meta["params"]
        assert replay[0] == pytest.approx(meta["demo_return"], abs=1e-9)
        assert replay[1] or len(states) == 200  # a CartPole episode ends where its demo ends
        if env_name == "Pendulum" and np.max(np.abs(states[:, 2])) == 8.0:
            clipped += 1  # v0 and v1 differ only once the speed clips: this demo tells them apart
            assert _replay(env_name, states, meta, "v1") is None
    assert clipped or env_name == "CartPole"


def test_save_and_load_experts_round_trip(tmp_path):
    with pytest.raises(FileNotFoundError):
        experts.load_experts("cartpole-mass", tmp_path)
    sets = experts.random_expert_set("cartpole-mass")
    experts.save_experts(sets, tmp_path)
    loaded = experts.load_experts("cartpole-mass", tmp_path)
    assert loaded.digest() == sets.digest() and loaded.meta == sets.meta
    assert all(np.array_equal(a, b) for a, b in zip(loaded.states, sets.states))
    assert [p.name for p in tmp_path.iterdir()] == ["experts_cartpole-mass.npz"]


@pytest.mark.parametrize("damage, shown", [  # damage(arrays, file bytes): new bytes or None
    (lambda a, raw: raw[:200], "damaged"), (lambda a, raw: b"", "damaged"),
    (lambda a, raw: b"hello", "damaged"),  # shown: what the message says is wrong
    (lambda a, raw: a["states_2"].__setitem__((0, 0), np.nan), r"states_2 .*not finite"),
    (lambda a, raw: a["states_1"].__setitem__((0, 0), np.inf), r"states_1 .*not finite"),
    (lambda a, raw: a.update(states_0=a["states_0"][:, :3]), r"states_0 .*float64 \(\d+, 3\)"),
    (lambda a, raw: a.update(states_0=a["states_0"].astype(np.float32)), r"states_0 .*float32"),
    (lambda a, raw: a.update(states_3=a["states_3"][:0]), r"states_3 .*\(0, 4\)"),
    (lambda a, raw: a.__delitem__("states_4"), r"got \[[^]]*'states_3'\]"),
    (lambda a, raw: a.update(extra=np.zeros(1)), r"got \['extra', "),
    (lambda a, raw: a.update(meta=np.array("{not json")), "JSONDecodeError"),
    (lambda a, raw: a.update(meta=np.array('{"setting": "cartpole-length"}')), "'cartpole-length'"),
], ids=["truncated", "empty", "not-a-zip", "nan", "inf", "dimension", "float32", "no-states",
        "missing-key", "extra-key", "bad-json", "other-setting"])
def test_a_damaged_demo_file_names_itself_the_damage_and_the_remedy(tmp_path, damage, shown):
    experts.save_experts(experts.random_expert_set("cartpole-mass"), tmp_path)
    path = experts.expert_file("cartpole-mass", tmp_path)
    with np.load(path) as f:
        arrays = {k: np.array(f[k]) for k in f.files}
    raw = damage(arrays, path.read_bytes())
    np.savez(path, **arrays) if raw is None else path.write_bytes(raw)
    with pytest.raises(ValueError, match=shown) as info:
        experts.load_experts("cartpole-mass", tmp_path)
    assert str(path) in str(info.value)
    assert re.search(r"--regenerate-experts .*--settings cartpole-mass\b", str(info.value))


def _recording_dqn(monkeypatch, returns):
    """dqn_numpy.train (cut to 2 episodes) and evaluate as train_expert calls them, recorded;
    the k-th evaluation of each call answers returns[k]: the test decides which seed is best."""
    trained, evaluated, real_train = [], [], experts.dqn_numpy.train

    def train(env, config, episodes, eval_env=None):
        agent = real_train(env, config, min(episodes, 2), eval_env=eval_env)[1]
        trained.append(dict(env=env, seed=config.seed, episodes=episodes, eval_env=eval_env,
                            agent=agent))
        return None, agent

    def evaluate(agent, env, episodes, seed):
        evaluated.append({"agent": agent, "env": env, "episodes": episodes, "seed": seed})
        return np.array(returns[(len(evaluated) - 1) % len(returns)])

    monkeypatch.setattr(experts.dqn_numpy, "train", train)
    monkeypatch.setattr(experts.dqn_numpy, "evaluate", evaluate)
    return trained, evaluated


@pytest.mark.parametrize("returns, best, version", [
    ([[1.0, 3.0], [5.0, 5.0]], 1, "v0"),     # the better evaluation wins
    ([[4.0, 4.0], [4.0, 4.0]], 0, "v1"),     # a tie keeps the earlier seed
])
def test_train_expert_keeps_the_best_seed_trained_on_the_parameters_and_pendulum_version(
        monkeypatch, returns, best, version):
    trained, evaluated = _recording_dqn(monkeypatch, returns)
    params = {"length": 0.5, "mass": 2.0}
    config = experts.ExpertConfig(episodes=2, seeds=(0, 1), eval_episodes=2, demo_seed=11,
                                  pendulum_version=version)
    states, meta = experts.train_expert("Pendulum", params, config)
    assert [(t["seed"], t["episodes"]) for t in trained] == [(0, 2), (1, 2)]
    for t, e in zip(trained, evaluated):  # each seed's agent evaluated on a second such env
        assert e["agent"] is t["agent"] and e["env"] is t["eval_env"] is not t["env"]
        for env in (t["env"], t["eval_env"]):
            assert (env.version, env.length, env.mass) == (version, 0.5, 2.0)
        assert e["episodes"] == 2 and e["seed"] != config.demo_seed   # not the demo's episode
    replay, ret = experts.dqn_numpy.rollout(envs.make("Pendulum", **params, version=version),
                                            trained[best]["agent"].greedy_action, 11)
    np.testing.assert_array_equal(states, replay)
    assert 0 < meta.pop("seconds") < 600
    assert meta == {"env": "Pendulum", "params": params, "train_seed": best,
                    "seeds_tried": [0, 1], "train_episodes": 2,
                    "eval_return_mean": np.mean(returns[best]),
                    "eval_return_std": np.std(returns[best]),
                    "demo_seed": 11, "demo_return": ret, "demo_length": len(replay)}


def test_train_expert_and_ensure_experts_default_to_expert_config(tmp_path, monkeypatch):
    trained, _ = _recording_dqn(monkeypatch, [[1.0], [2.0]])
    params = {"length": 1.2, "masscart": 5.0}
    (states, meta), (again, _) = (experts.train_expert("CartPole", params) for _ in range(2))
    assert [(t["seed"], t["episodes"]) for t in trained] == [(0, 400), (1, 400)] * 2
    assert {(t["env"].length, t["env"].masscart) for t in trained} == {(1.2, 5.0)}
    assert np.array_equal(states, again) and states.shape == (meta["demo_length"], 4)
    assert (meta["params"], meta["train_seed"], meta["demo_seed"]) == (params, 1, 2021)
    configs = []
    monkeypatch.setattr(experts, "train_expert", lambda e, p, c: configs.append(c) or 1 / 0)
    with concurrent.futures.ThreadPoolExecutor(1) as ex, pytest.raises(RuntimeError):
        experts.ensure_experts(["cartpole-mass"], executor=ex, data_dir=tmp_path, progress=quiet)
    assert configs == [experts.ExpertConfig()] * 5


def test_random_expert_set_plays_each_expert_on_its_own_dynamics_seeded_and_capped_at_steps():
    a, b = (experts.random_expert_set("cartpole-length", steps=7, seed=s) for s in (3, 4))
    assert a.digest() == experts.random_expert_set("cartpole-length", steps=7, seed=3).digest()
    assert a.digest() != b.digest() and all(1 <= len(s) <= 7 for s in a.states)
    changed = [s.copy() for s in a.states]
    changed[3][2, 1] += 1e-12  # the digest (16 hex digits) follows every value
    assert len(a.digest()) == 16 and a.digest() != dataclasses.replace(
        a, states=tuple(changed)).digest()
    assert [len(s) for s in experts.random_expert_set("pendulum-length", steps=7).states] == [7] * 5
    assert [len(s) for s in experts.random_expert_set("pendulum-mass", steps=1).states] == [1] * 5
    # the 0.001 kg cart falls within 3 steps whatever it does; the 1 kg agent's cart does not
    light = experts.random_expert_set("cartpole-mass", steps=40, seed=5).states[0]
    agent = experts.dqn_numpy.rollout(envs.make("CartPole", max_steps=40), lambda obs: 0, 5)[0]
    assert len(light) <= 3 < len(agent)


def test_ensure_experts_loads_every_cached_setting_without_training(monkeypatch):
    monkeypatch.setattr(experts, "train_expert", _raising(AssertionError("trained")))
    loaded = experts.ensure_experts(list(experts.SETTINGS), progress=quiet)
    assert list(loaded) == list(experts.SETTINGS)
    assert all(loaded[s].digest() == experts.load_experts(s).digest() for s in loaded)


def test_ensure_experts_trains_saves_loads_and_regenerates(tmp_path, monkeypatch):
    calls, lines, real = [], [], experts.train_expert
    monkeypatch.setattr(experts, "train_expert", lambda env_name, params, config:
                        calls.append(params) or real(env_name, params, config))

    def ensure(**kwargs):
        return experts.ensure_experts(["cartpole-mass"], executor=ex, data_dir=tmp_path,
                                      progress=lines.append, **kwargs)["cartpole-mass"]

    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        first = ensure(config=TINY_EXPERTS)
        assert len(calls) == 5 and sum(x.startswith("expert cartpole-mass") for x in lines) == 5
        loaded = ensure(config=TINY_EXPERTS)  # from the file it saved
        assert len(calls) == 5 and (loaded.digest(), loaded.meta) == (first.digest(), first.meta)
        again = ensure(regenerate=True, config=dataclasses.replace(TINY_EXPERTS, demo_seed=7))
    assert len(calls) == 10 and [m["demo_seed"] for m in again.meta] == [7] * 5
    assert experts.load_experts("cartpole-mass", tmp_path).digest() == again.digest()


@pytest.mark.parametrize("error, raised, shown", [
    (ArithmeticError("no expert"), RuntimeError, "expert trainings failed.*no expert"),
    (KeyboardInterrupt(), experts.sweep.Interrupted, "{folder}"),  # a stop names the folder
])
def test_ensure_experts_trains_on_a_pool_of_the_workers_asked_and_saves_nothing_on_a_failure(
        tmp_path, monkeypatch, error, raised, shown):
    sizes = []
    monkeypatch.setattr(experts.sweep, "pool", lambda workers=None: sizes.append(workers)
                        or concurrent.futures.ThreadPoolExecutor(workers))
    monkeypatch.setattr(experts, "train_expert", _raising(error))
    with pytest.raises(raised, match=shown.format(folder=re.escape(str(tmp_path)))):
        experts.ensure_experts(["cartpole-mass"], workers=1, data_dir=tmp_path, progress=quiet)
    assert sizes == [1] and not list(tmp_path.iterdir())


@pytest.mark.parametrize("call, error, shown", [
    (lambda: experts.ExpertConfig(episodes=0), ValueError, r"\bepisodes\b.*got 0"),
    (lambda: experts.ExpertConfig(eval_episodes=0), ValueError, r"\beval_episodes\b.*got 0"),
    (lambda: experts.ExpertConfig(demo_seed=-1), ValueError, r"\bdemo_seed\b.*got -1"),
    (lambda: experts.ExpertConfig(seeds=[0, 1]), TypeError, r"\bseeds\b.*\[0, 1\]"),
    (lambda: experts.ExpertConfig(seeds=()), TypeError, r"\bseeds\b.*\(\)"),
    (lambda: experts.ExpertConfig(seeds=(0, 0)), ValueError, r"\bseeds\b.*\[0, 0\]"),
    (lambda: experts.ExpertConfig(pendulum_version="v3"), ValueError, r"pendulum_version\b.*'v3'"),
    (lambda: experts.expert_params("pendulum"), ValueError, r"\bsetting\b.*'pendulum'"),
    (lambda: experts.load_experts("pendulum"), ValueError, r"\bsetting\b.*'pendulum'"),
    (lambda: experts.ensure_experts(["pendulum"]), ValueError, r"\bsettings\b.*'pendulum'"),
    (lambda: experts.ensure_experts(["pendulum-mass"], regenerate=1), TypeError, r"regenerate.*1"),
    (lambda: experts.random_expert_set("pendulum"), ValueError, r"\bsetting\b.*'pendulum'"),
    (lambda: experts.random_expert_set("pendulum-mass", steps=0), ValueError, r"\bsteps\b.*got 0"),
])
def test_the_expert_functions_refuse_bad_arguments_naming_them_and_the_value(call, error, shown):
    with pytest.raises(error, match=shown):
        call()


def _fake_expert(env_name, params, config):
    """A 'trained' expert without training: CartPole's fail, Pendulum's play 3 zero states."""
    if env_name == "CartPole":
        raise ArithmeticError("no expert")
    return np.zeros((3, 3)), {"params": params, "eval_return_mean": -1.0, "demo_length": 3,
                              "seconds": 2.0}


def test_ensure_experts_saves_each_set_once_its_experts_are_trained_and_names_a_failure(
        tmp_path, monkeypatch):
    monkeypatch.setattr(experts, "train_expert", _fake_expert)
    lines = []
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        with pytest.raises(RuntimeError, match=r"expert trainings failed.*cartpole-mass.*no expert"):
            experts.ensure_experts(["pendulum-mass", "cartpole-mass"], executor=ex,
                                   data_dir=tmp_path, progress=lines.append)
    assert [p.name for p in tmp_path.iterdir()] == ["experts_pendulum-mass.npz"]
    saved = experts.load_experts("pendulum-mass", tmp_path)
    assert [m["params"] for m in saved.meta] == list(experts.expert_params("pendulum-mass"))
    assert sorted(x for x in lines if x.startswith("expert ")) == sorted(
        f"expert pendulum-mass {p}: eval return -1.0, demo length 3"
        for p in experts.expert_params("pendulum-mass"))
