"""Tests of envs.py and dqn_numpy.py with the tools a Gymnasium user already runs:
Stable-Baselines3's checker, dqn_numpy.train on Gymnasium's action spaces, the README's
snippets of the envs and of the DQN on Gymnasium, and docs/GYMNASIUM.md's, each run as
written, alone, in a fresh interpreter."""

import os
import pathlib
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

import dqn_numpy

ROOT = pathlib.Path(__file__).resolve().parent.parent
GYM_REASON = "gymnasium is the test-only oracle for the Gymnasium API (pip install gymnasium)"
SB3_REASON = "stable-baselines3 runs docs/GYMNASIUM.md's learner (pip install -r requirements-bench.txt: PyTorch)"
IDS = ["smmotil/CartPole-v1", "smmotil/Pendulum-v0", "smmotil/Pendulum-v1"]
TABLE_1 = {"CartPole": {"masscart": 0.001}, "Pendulum": {"length": 1.7}}   # the extreme experts


@pytest.mark.parametrize("env_id, params", [(env_id, params) for env_id in IDS for params in (
    {}, TABLE_1[env_id[8:-3]])] + [(IDS[2], {"continuous": True, "mass": 0.1})], ids=str)
def test_stable_baselines3_check_env_passes_with_only_its_advice_on_box_actions(env_id, params):
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    pytest.importorskip("stable_baselines3", reason=SB3_REASON)
    from stable_baselines3.common.env_checker import check_env
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(f"envs:{env_id}", **params))
    messages = [str(w.message) for w in caught if "out of date" not in str(w.message)]
    # a continuous Pendulum is advised a [-1, 1] float32 Box, as Gymnasium's own Pendulum-v1
    advice = ["symmetric and normalized Box", "dtype float64"] if params.get("continuous") else []
    assert len(messages) == len(advice) and all(a in m for a, m in zip(advice, messages))


def gymnasium_pendulum(action_space, to_index):
    """A 3-torque ``envs`` Pendulum seen by Gymnasium through ``action_space``, which
    ``to_index`` maps to its actions 0, 1, 2; the actions it was given are in ``.given``."""
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    env = gym.make("envs:smmotil/Pendulum-v1", torques=(-2.0, 0.0, 2.0))
    given = []
    wrapped = gym.wrappers.TransformAction(
        env, lambda a: given.append(a) or to_index(a), action_space=action_space)
    wrapped.given = given
    return wrapped


def test_train_refuses_a_multibinary_action_space_naming_it():
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    env = gymnasium_pendulum(gym.spaces.MultiBinary(3), lambda a: int(np.sum(a)) % 3)
    with pytest.raises(TypeError, match=r"MultiBinary\(3\)"):   # it has .n, but is not Discrete
        dqn_numpy.train(env, dqn_numpy.DQNConfig(max_steps=5), episodes=1)


def test_train_drives_a_discrete_space_with_a_start_through_all_its_actions():
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    env = gymnasium_pendulum(gym.spaces.Discrete(3, start=-1), lambda a: int(a) + 1)
    config = dqn_numpy.DQNConfig(max_steps=20, learning_starts=10, eval_every=2, eval_episodes=1)
    history, _ = dqn_numpy.train(env, config, episodes=2)
    assert len(history["return"]) == 2 and sorted(set(map(int, env.given))) == [-1, 0, 1]


def doc_snippets(start, doc="README.md"):
    """The python blocks of ``doc`` (the README, or a file of docs/) from the line starting
    with ``start`` to the next bold-lead paragraph or section."""
    text = (ROOT / doc).read_text()
    part = re.split(r"\n(?=\*\*|## )", text.split("\n" + start, 1)[1])[0]
    return re.findall(r"```python\n(.*?)```", part, flags=re.S)


def run_alone(code, timeout):
    """stdout lines of ``code`` run in a fresh interpreter from the repository's root."""
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, check=True,   # one torch thread: the machine is shared
                          env={**os.environ, "OMP_NUM_THREADS": "1"}).stdout.splitlines()


def test_readme_environments_snippet_runs_alone():
    (code,) = doc_snippets("**The environments**")
    env, total = re.fullmatch(r"(CartPole\(.*\)) (\d+\.0)", run_alone(code, 120)[-1]).groups()
    assert env.startswith("CartPole(length=1.2, ") and 1 <= float(total) <= 200


@pytest.mark.slow
def test_readme_dqn_on_gymnasium_snippet_runs_alone():
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    (code,) = doc_snippets("**The DQN on any env")
    last_returns, eval_return = re.fullmatch(r"\[(.*)\] (\S+)", run_alone(code, 600)[-1]).groups()
    assert len(last_returns.split()) == 10 and 1.0 <= float(eval_return) <= 200.0


def test_docs_gymnasium_snippet_runs_alone():
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    code = doc_snippets("Where Gymnasium is installed", "docs/GYMNASIUM.md")[0]
    assert "check_env(" in code and run_alone(code, 120)[-1] == "1.0 (400, 600, 3)"


@pytest.mark.slow
def test_docs_stable_baselines3_snippet_runs_alone():
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    pytest.importorskip("stable_baselines3", reason=SB3_REASON)
    (code,) = doc_snippets("**Stable-Baselines3**", "docs/GYMNASIUM.md")
    assert "PPO(" in code and "make_vec_env(" in code and "imitation_reward_fn(" in code
    lengths, shape = re.fullmatch(r"\[(.*)\] \((\d+),\)", run_alone(code, 300)[-1]).groups()
    lengths = [int(n) for n in lengths.split(", ")]
    assert len(lengths) == 5 and min(lengths) >= 1 and int(shape) == lengths[0]


def test_gymnasium_vector_envs_step_the_registered_ids():
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    for mode in ("sync", "async"):       # async: worker processes import envs anew
        vec = gym.make_vec("envs:smmotil/CartPole-v1", num_envs=2, vectorization_mode=mode,
                           length=1.2)
        obs, _ = vec.reset(seed=0)
        rewards = vec.step(np.array([0, 1]))[1]
        vec.close()
        assert obs.shape == (2, 4) and rewards.tolist() == [1.0, 1.0]
