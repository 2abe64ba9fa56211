"""Tests of smmotil: every identity the paper claims, checked by a number.

One file, one section per module, in the order a reader meets them:
    1. envs.py       -- agreement with Gymnasium 1.4 step by step, seeding, bad input
    2. dqn_numpy.py  -- gradient checks, Adam, replay, determinism, a short training run
    3. smmotil.py    -- sliced W2 / multi-marginal identities against POT and exact LPs
    4. smmotil.py    -- the experiment runner: files, resume, imitation rewards in replay
    5. benchmarks.py and experiments.ipynb -- smoke test of the table; the notebook runs

Run (the command CI runs, see README):
    python -m pytest -q --doctest-modules test_smmotil.py smmotil.py envs.py dqn_numpy.py benchmarks.py

The file imports with numpy alone.  Tests that need a test-only oracle (Gymnasium, POT,
SciPy's linprog, nbclient, torch) skip with the reason when it is not installed;
.ci/run installs all of them, so nothing is skipped in CI.
"""

import concurrent.futures
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

import dqn_numpy as dq
import envs
import smmotil
from envs import PAPER_EXPERTS, CartPole, Pendulum, expert_params, make
from smmotil import (
    Standardizer,
    barycenter_w2_costs,
    barycentric_cost,
    concatenate_and_subsample,
    cost_to_reward,
    multimarginal_cost,
    sample_directions,
    sliced_mw2_costs,
    sliced_mw2_squared,
    sliced_w2_costs,
    sliced_w2_squared,
    w2_1d_costs,
)

# =========================================================================================
# 1. envs.py
# =========================================================================================

_TOL = 1e-9
_GYM_REASON = "gymnasium is the test-only oracle for the physics (pip install gymnasium)"
# Torques beyond ±2 exercise Gymnasium's actuator clip.
_WIDE_TORQUES = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


def _all_params(name):
    """Agent plus the ten experts of Table 1 for ``name``, as constructor kwargs."""
    experts = PAPER_EXPERTS[name]["experts"]
    out = [dict(PAPER_EXPERTS[name]["agent"])]
    for varied in experts:
        out.extend(expert_params(name, varied))
    return out


def _ids(params_list):
    return ["-".join(f"{k}={v}" for k, v in p.items()) for p in params_list]


_PENDULUM_PARAMS = _all_params("Pendulum")
_CARTPOLE_PARAMS = _all_params("CartPole")


# ----------------------------------------------------------------------------------------
# Gymnasium oracles
# ----------------------------------------------------------------------------------------

def _old_gym_pendulum_v0_class():
    """Gymnasium's PendulumEnv with its step reordered as gym <= 0.20's Pendulum-v0.

    The angle is integrated with the UNCLIPPED speed, then the speed is clipped. Old gym
    wrote the gravity term as -3g/(2l) sin(θ + π), the same function; it is kept as
    sin(θ) here because rounding θ + π at large unwrapped θ (a spinning rod) moved
    rewards by up to 3e-9 over 200 steps (measured at l = 1, m = 1.2), above the 1e-9
    tolerance, while only the step ORDER is under test.
    """
    from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

    class _OldGymPendulumV0(PendulumEnv):
        def step(self, u):
            th, thdot = self.state
            g, m, l, dt = self.g, self.m, self.l, self.dt
            u = np.clip(u, -self.max_torque, self.max_torque)[0]
            costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
            newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
            newth = th + newthdot * dt
            newthdot = np.clip(newthdot, -self.max_speed, self.max_speed)
            self.state = np.array([newth, newthdot])
            return self._get_obs(), -costs, False, False, {}

    return _OldGymPendulumV0


def _gym_pendulum(gym, length, mass, version):
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    raw = PendulumEnv() if version == "v1" else _old_gym_pendulum_v0_class()()
    raw.l = length   # PendulumEnv reads l and m on every step: nothing derived to refresh
    raw.m = mass
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def _gym_cartpole(gym, length, masscart):
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    raw = CartPoleEnv()
    raw.length = length
    raw.masscart = masscart
    # CartPoleEnv caches these in __init__; without this the assignments above are stale
    raw.total_mass = raw.masspole + raw.masscart
    raw.polemass_length = raw.masspole * raw.length
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def _compare_pendulum_episodes(gym, params, version, n_episodes=4):
    """Run both pendulums side by side; return (max state error, speed-clip hits,
    torque-clip hits, max reward error, min reward, steps)."""
    ours = Pendulum(**params, torques=_WIDE_TORQUES, version=version)
    theirs = _gym_pendulum(gym, params["length"], params["mass"], version)
    rng = np.random.default_rng(12345)
    big = (_WIDE_TORQUES.index(-3.0), _WIDE_TORQUES.index(3.0))
    worst_state = worst_reward = 0.0
    speed_hits = torque_hits = steps = 0
    min_reward = 0.0
    for episode in range(n_episodes):
        obs, _ = ours.reset(seed=episode)
        their_obs, _ = theirs.reset(seed=episode)
        np.testing.assert_array_equal(ours.state, theirs.unwrapped.state)
        truncated = False
        while not truncated:
            if episode % 2:   # bang-bang energy pumping: drives |θ̇| into the ±8 clip
                action = big[1] if ours.state[1] >= 0 else big[0]
            else:
                action = int(rng.integers(len(_WIDE_TORQUES)))
            torque_hits += abs(_WIDE_TORQUES[action]) > 2.0
            obs, reward, terminated, truncated, _ = ours.step(action)
            their_obs, their_reward, their_term, their_trunc, _ = theirs.step(
                np.array([_WIDE_TORQUES[action]]))
            assert (terminated, truncated) == (their_term, their_trunc)
            assert not terminated
            worst_state = max(worst_state, float(np.max(np.abs(
                np.array(ours.state) - theirs.unwrapped.state))))
            worst_reward = max(worst_reward, abs(reward - float(their_reward)))
            np.testing.assert_allclose(obs, their_obs, atol=1e-6)
            speed_hits += abs(ours.state[1]) == 8.0
            min_reward = min(min_reward, reward)
            steps += 1
    return worst_state, speed_hits, torque_hits, worst_reward, min_reward, steps


def _cartpole_policy(state, rng, episode):
    if episode % 2:   # simple linear controller: long episodes, some reach truncation
        x, x_dot, theta, theta_dot = state
        return int(theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0)
    return int(rng.integers(2))


# ----------------------------------------------------------------------------------------
# Agreement with Gymnasium
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("params", _PENDULUM_PARAMS, ids=_ids(_PENDULUM_PARAMS))
def test_pendulum_v1_matches_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=_GYM_REASON)
    worst, speed_hits, torque_hits, worst_r, min_r, steps = _compare_pendulum_episodes(
        gym, params, "v1")
    assert steps == 4 * 200
    assert worst < _TOL
    assert worst_r < _TOL
    assert speed_hits > 0 and torque_hits > 0
    assert min_r >= -16.2736044


@pytest.mark.parametrize("params", _PENDULUM_PARAMS, ids=_ids(_PENDULUM_PARAMS))
def test_pendulum_v0_matches_old_gym_step_order(params):
    gym = pytest.importorskip("gymnasium", reason=_GYM_REASON)
    worst, speed_hits, torque_hits, worst_r, _, steps = _compare_pendulum_episodes(
        gym, params, "v0")
    assert steps == 4 * 200
    assert worst < _TOL
    assert worst_r < _TOL
    assert speed_hits > 0 and torque_hits > 0


def test_pendulum_v0_and_v1_differ_only_when_speed_clip_is_active():
    clipped, free = [], []
    for version in ("v0", "v1"):
        # short rod, full torque: the speed clip is hit within a few steps
        env = Pendulum(length=0.3, version=version)
        env.state = (math.pi, 0.0)
        clipped.append([env.step(4)[0] for _ in range(50)])
        # agent rod, no torque, small swing: |θ̇| stays far below 8
        env = Pendulum(version=version)
        env.state = (0.5, 0.0)
        free.append([env.step(2)[0] for _ in range(200)])
    assert np.max(np.abs(np.array(clipped[0]) - np.array(clipped[1]))) > 0.1
    assert np.max(np.abs(np.array(free[0]) - np.array(free[1]))) == 0.0


@pytest.mark.parametrize("params", _CARTPOLE_PARAMS, ids=_ids(_CARTPOLE_PARAMS))
def test_cartpole_matches_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=_GYM_REASON)
    ours = CartPole(**params)
    theirs = _gym_cartpole(gym, params["length"], params["masscart"])
    rng = np.random.default_rng(54321)
    worst = 0.0
    steps = episode = terminations = 0
    while steps < 1200:   # many episodes: reset both and continue until enough steps
        ours.reset(seed=episode)
        theirs.reset(seed=episode)
        np.testing.assert_array_equal(ours.state, theirs.unwrapped.state)
        done = False
        while not done:
            action = _cartpole_policy(ours.state, rng, episode)
            obs, reward, terminated, truncated, _ = ours.step(action)
            their_obs, their_reward, their_term, their_trunc, _ = theirs.step(action)
            assert (terminated, truncated) == (their_term, their_trunc)
            assert reward == their_reward == 1.0
            worst = max(worst, float(np.max(np.abs(
                np.array(ours.state) - theirs.unwrapped.state))))
            np.testing.assert_allclose(obs, their_obs, rtol=1e-6, atol=1e-6)
            done = terminated or truncated
            terminations += terminated
            steps += 1
        episode += 1
    assert worst < _TOL
    assert terminations > 0


def test_cartpole_agent_reaches_truncation_in_comparison_with_gymnasium():
    gym = pytest.importorskip("gymnasium", reason=_GYM_REASON)
    ours = CartPole()
    theirs = _gym_cartpole(gym, 0.5, 1.0)
    ours.reset(seed=1)
    theirs.reset(seed=1)
    rng = np.random.default_rng(0)
    flags = []
    for _ in range(200):
        action = _cartpole_policy(ours.state, rng, episode=1)
        flags.append((ours.step(action)[2:4], theirs.step(action)[2:4]))
    assert flags[-1] == ((False, True), (False, True))
    assert all(a == b for a, b in flags)


def test_gymnasium_cartpole_ignores_masscart_assigned_after_construction():
    gym = pytest.importorskip("gymnasium", reason=_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    stale = CartPoleEnv()
    stale.masscart = 0.001   # no recompute of total_mass: Gymnasium's pitfall
    light, agent = CartPole(masscart=0.001), CartPole(masscart=1.0)
    start = (0.01, 0.0, 0.02, 0.0)
    stale.state = np.array(start)
    light.state = agent.state = start
    stale_obs, light_obs, agent_obs = stale.step(1)[0], light.step(1)[0], agent.step(1)[0]
    assert np.max(np.abs(stale_obs - agent_obs)) < 1e-6
    assert np.max(np.abs(stale_obs - light_obs)) > 1.0


@pytest.mark.parametrize("seed", [0, 1, 7, 123, 2**31 + 5])
def test_reset_seed_gives_gymnasium_initial_state(seed):
    gym = pytest.importorskip("gymnasium", reason=_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    for ours, theirs in ((Pendulum(), PendulumEnv()), (CartPole(), CartPoleEnv())):
        ours.reset(seed=seed)
        theirs.reset(seed=seed)
        np.testing.assert_array_equal(ours.state, theirs.state)
        ours.reset()   # unseeded resets continue the same Generator in both
        theirs.reset()
        np.testing.assert_array_equal(ours.state, theirs.state)


# ----------------------------------------------------------------------------------------
# Determinism, the masscart = 0.001 expert, shapes, truncation
# ----------------------------------------------------------------------------------------

def _rollout(env, seed, n_steps):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, _ = env.step(int(rng.integers(env.n_actions)))
        out.append(np.append(obs, reward))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate(out)


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_same_seed_gives_identical_trajectories(name):
    a = _rollout(make(name), 3, 500)
    b = _rollout(make(name), 3, 500)
    c = _rollout(make(name), 4, 500)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or np.max(np.abs(a - c)) > 0.0


def _longest_episode(env, state, depth):
    """Most steps any action sequence of length <= depth lasts from ``state``
    (the terminating step counted); exhaustive search."""
    if depth == 0:
        return 0
    best = 0
    for action in range(env.n_actions):
        env.state = state
        _, _, terminated, _, _ = env.step(action)
        best = max(best, 1 if terminated else 1 + _longest_episode(env, env.state,
                                                                   depth - 1))
    return best


def test_cartpole_masscart_0001_no_sequence_survives_past_step_2():
    zero = (0.0, 0.0, 0.0, 0.0)
    assert _longest_episode(CartPole(length=0.5, masscart=0.001), zero, depth=8) == 2
    # the agent's cart survives the whole search depth from the same state
    assert _longest_episode(CartPole(length=0.5, masscart=1.0), zero, depth=8) == 8


@pytest.mark.parametrize("name, dim", [("Pendulum", 3), ("CartPole", 4)])
def test_observations_are_fresh_float64_arrays_of_obs_dim(name, dim):
    env = make(name)
    obs, info = env.reset(seed=0)
    assert (obs.dtype, obs.shape, env.obs_dim, info) == (np.float64, (dim,), dim, {})
    obs2, reward, terminated, truncated, info = env.step(0)
    assert (obs2.dtype, obs2.shape, type(reward), type(terminated), type(truncated)) == (
        np.float64, (dim,), float, bool, bool)
    before = env.state
    obs2[:] = 99.0   # the caller owns the array: the env state must not change
    assert env.state == before
    assert len(env.state) == (2 if name == "Pendulum" else 4)


def test_n_actions_follows_torques():
    assert Pendulum().n_actions == 5
    assert Pendulum(torques=_WIDE_TORQUES).n_actions == 7
    assert CartPole().n_actions == 2


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_truncation_at_max_steps(name):
    env = make(name, max_steps=5)
    env.reset(seed=0)
    env.state = (0.0,) * len(env.state)   # CartPole: 5 steps from rest stay inside
    flags = [env.step(0)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    assert env.elapsed_steps == 5
    with pytest.raises(RuntimeError, match="truncated at step 5"):
        env.step(0)
    env.reset()
    assert env.elapsed_steps == 0 and env.step(0)[3] is False


def test_cartpole_step_after_termination_raises_until_reset():
    env = CartPole(masscart=0.001)
    env.state = (0.0, 0.0, 0.0, 0.0)
    assert [env.step(1)[2] for _ in range(2)] == [False, True]
    with pytest.raises(RuntimeError, match="terminated at step 2"):
        env.step(1)
    env.reset(seed=0)
    assert env.step(1)[3] is False


def test_step_before_reset_raises():
    for env in (Pendulum(), CartPole()):
        with pytest.raises(RuntimeError, match=r"before reset\(\)"):
            env.step(0)


def test_numpy_integer_actions_equal_int_actions():
    a, b = Pendulum(), Pendulum()
    a.state = b.state = (1.0, 0.5)
    obs_a, r_a = a.step(np.int64(3))[:2]
    obs_b, r_b = b.step(3)[:2]
    assert np.array_equal(obs_a, obs_b) and r_a == r_b


def test_derived_quantities_follow_parameters():
    env = CartPole(length=1.2, masscart=5.0, masspole=0.2)
    assert abs(env.total_mass - 5.2) < 1e-15 and abs(env.polemass_length - 0.24) < 1e-15
    pend = Pendulum(length=0.5, mass=2.0, gravity=10.0)
    assert abs(pend.torque_coefficient - 6.0) < 1e-15
    assert abs(pend.gravity_coefficient - 30.0) < 1e-15


def test_paper_experts_table_is_table_1():
    assert {k: {kk: dict(vv) for kk, vv in v.items()} for k, v in PAPER_EXPERTS.items()} == {
        "Pendulum": {"agent": {"length": 1.0, "mass": 1.0},
                     "experts": {"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                                 "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}},
        "CartPole": {"agent": {"length": 0.5, "masscart": 1.0},
                     "experts": {"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                                 "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}},
    }
    assert expert_params("CartPole", "masscart")[0] == {"length": 0.5, "masscart": 0.001}
    assert len(_PENDULUM_PARAMS) == len(_CARTPOLE_PARAMS) == 11
    with pytest.raises(TypeError):
        PAPER_EXPERTS["Pendulum"]["agent"]["length"] = 2.0


# ----------------------------------------------------------------------------------------
# Bad input
# ----------------------------------------------------------------------------------------

_BAD_NUMBERS = [(0.0, ValueError), (-1.0, ValueError), (float("nan"), ValueError),
                (float("inf"), ValueError), ("1.0", TypeError), (True, TypeError),
                (None, TypeError)]


@pytest.mark.parametrize("value, error", _BAD_NUMBERS)
@pytest.mark.parametrize("name, arg", [("Pendulum", "length"), ("Pendulum", "mass"),
                                       ("Pendulum", "gravity"), ("CartPole", "length"),
                                       ("CartPole", "masscart"), ("CartPole", "masspole"),
                                       ("CartPole", "gravity")])
def test_bad_physical_parameter_raises_naming_it(name, arg, value, error):
    with pytest.raises(error, match=rf"^{arg} must be .*got {value!r}"):
        make(name, **{arg: value})


@pytest.mark.parametrize("value, error", [(0, ValueError), (-3, ValueError),
                                          (1.5, TypeError), (200.0, TypeError),
                                          (True, TypeError)])
def test_bad_max_steps_raises_naming_it(value, error):
    for cls in (Pendulum, CartPole):
        with pytest.raises(error, match=rf"max_steps must be .*got {value!r}"):
            cls(max_steps=value)


@pytest.mark.parametrize("torques, error", [((), ValueError), ("abc", TypeError),
                                            ((1.0, "2"), TypeError),
                                            ((0.0, float("nan")), ValueError),
                                            ((True, 1.0), TypeError), (2.0, TypeError)])
def test_bad_torques_raise_naming_them(torques, error):
    with pytest.raises(error, match="torques"):
        Pendulum(torques=torques)


@pytest.mark.parametrize("version", ["v2", "V1", 1, None])
def test_unknown_pendulum_version_raises(version):
    with pytest.raises(ValueError, match=rf"version must be one of .*got {version!r}"):
        Pendulum(version=version)


@pytest.mark.parametrize("name", ["Acrobot", "pendulum", None])
def test_unknown_env_name_raises(name):
    with pytest.raises(ValueError, match=rf"name must be one of .*got {name!r}"):
        make(name)


@pytest.mark.parametrize("action, error", [(1.0, TypeError), (True, TypeError),
                                           (np.bool_(False), TypeError),
                                           (np.float64(1.0), TypeError), ("1", TypeError),
                                           (None, TypeError), (-1, ValueError),
                                           (5, ValueError), (np.int64(7), ValueError)])
def test_bad_action_raises_naming_it(action, error):
    env = Pendulum()
    env.reset(seed=0)
    with pytest.raises(error, match=r"action must be an integer in range\(5\), got"):
        env.step(action)
    cart = CartPole()
    cart.reset(seed=0)
    with pytest.raises(error, match=r"action must be an integer in range\(2\), got"):
        cart.step(action)
    assert env.elapsed_steps == 0 and cart.elapsed_steps == 0


@pytest.mark.parametrize("value, error", [((1.0,), ValueError), ((1.0, 2.0, 3.0), ValueError),
                                          ((float("nan"), 0.0), ValueError),
                                          ((0.0, float("inf")), ValueError),
                                          (("a", 0.0), TypeError), ((True, 0.0), TypeError),
                                          ("ab", TypeError), (None, TypeError),
                                          (3.0, TypeError)])
def test_bad_state_assignment_raises_naming_state(value, error):
    env = Pendulum()
    with pytest.raises(error, match=r"Pendulum\.state must be a length-2"):
        env.state = value
    assert env.state is None


def test_bad_cartpole_state_assignment_raises_naming_state():
    env = CartPole()
    with pytest.raises(ValueError, match=r"CartPole\.state must be a length-4 .*3 values"):
        env.state = (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"theta=nan"):
        env.state = np.array([0.0, 0.0, np.nan, 0.0])
    env.state = np.array([0.0, 1.0, 0.0, 0.0])
    assert env.state == (0.0, 1.0, 0.0, 0.0) and type(env.state[1]) is float


@pytest.mark.parametrize("seed, error", [(-1, ValueError), (1.5, TypeError),
                                         (True, TypeError), ("0", TypeError)])
def test_bad_seed_raises_naming_it(seed, error):
    with pytest.raises(error, match=rf"seed must be .*got {seed!r}"):
        CartPole().reset(seed=seed)


@pytest.mark.parametrize("name, arg", [("Pendulum", "length"), ("Pendulum", "mass"),
                                       ("CartPole", "length"), ("CartPole", "masscart")])
def test_parameters_are_read_only(name, arg):
    env = make(name)
    before = getattr(env, arg)
    with pytest.raises(AttributeError, match=rf"{name}\.{arg} is read-only"):
        setattr(env, arg, 2.0)
    assert getattr(env, arg) == before


# =========================================================================================
# 2. dqn_numpy.py
# =========================================================================================
def _rel_err(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(a) + np.linalg.norm(b), 1e-300)


def _fd_grad(f, params, h=1e-6):
    """Central finite differences of scalar f() w.r.t. the array ``params`` (in place)."""
    g = np.empty_like(params)
    for i in range(params.size):
        old = params[i]
        params[i] = old + h
        fp = f()
        params[i] = old - h
        fm = f()
        params[i] = old
        g[i] = (fp - fm) / (2 * h)
    return g


def _filled_agent(config, n=300, seed=0, reward_scale=1.0):
    agent = dq.DQNAgent(4, 3, config)
    rng = np.random.default_rng(seed)
    agent.buffer.add(rng.normal(size=(n, 4)), rng.integers(0, 3, n),
                     reward_scale * rng.normal(size=n), rng.normal(size=(n, 4)),
                     rng.random(n) < 0.2)
    return agent


@pytest.mark.parametrize("sizes,batch", [((3, 5, 2), 4), ((4, 64, 64, 2), 32),
                                         ((2, 7, 3, 5, 1), 6), ((6, 1), 3)])
def test_mlp_gradient_matches_finite_differences(sizes, batch):
    rng = np.random.default_rng(1)
    net = dq.MLP(sizes, rng)
    x = rng.normal(size=(batch, sizes[0]))
    w = rng.normal(size=(batch, sizes[-1]))          # L = Σ w ⊙ y, so dL/dy = w
    net.forward(x)
    g = net.backward(w)
    fd = _fd_grad(lambda: float(np.sum(w * net.forward(x))), net.params)
    assert _rel_err(g, fd) < 1e-6


@pytest.mark.parametrize("loss", ["huber", "mse"])
def test_td_loss_gradient_matches_finite_differences(loss):
    cfg = dq.DQNConfig(hidden=(16, 16), batch_size=32, loss=loss)
    agent = _filled_agent(cfg, reward_scale=3.0)     # |δ| on both sides of κ = 1
    agent.target.params[:] += 0.1 * np.random.default_rng(2).normal(size=agent.target.n_params)
    blk = agent.buffer.sample_block(32).copy()
    _, g = agent.loss_and_grad(blk)
    g = g.copy()
    delta = agent._delta
    if loss == "huber":
        assert 0 < np.sum(np.abs(delta) > 1) < len(delta)
    fd = _fd_grad(lambda: agent.loss_and_grad(blk)[0], agent.online.params)
    assert _rel_err(g, fd) < 1e-6


def test_td_loss_value_is_mean_huber_of_td_error():
    cfg = dq.DQNConfig(hidden=(8,), batch_size=16)
    agent = _filled_agent(cfg, reward_scale=3.0)
    blk = agent.buffer.sample_block(16).copy()
    loss, _ = agent.loss_and_grad(blk)
    d = blk.shape[0]
    s, s2 = blk[:4].T, blk[5:9].T
    a = blk[10:13].argmax(axis=0)
    r, nd = blk[13], blk[14]
    y = r + 0.99 * nd * agent.target.forward(s2).max(axis=1)
    delta = agent.online.forward(s)[np.arange(16), a] - y
    huber = np.where(np.abs(delta) <= 1, 0.5 * delta**2, np.abs(delta) - 0.5)
    assert d == 15
    assert abs(loss - huber.mean()) < 1e-12


def test_adam_single_step_matches_hand_arithmetic():
    p = np.array([1.0, -2.0, 0.5])
    g = np.array([0.3, -4.0, 1e-9])
    opt = dq.Adam(p, lr=0.01, beta1=0.9, beta2=0.999, eps=1e-8)
    opt.step(g)
    m = 0.1 * g
    v = 0.001 * g**2
    m_hat, v_hat = m / (1 - 0.9), v / (1 - 0.999)
    expected = np.array([1.0, -2.0, 0.5]) - 0.01 * m_hat / (np.sqrt(v_hat) + 1e-8)
    np.testing.assert_allclose(p, expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(opt.m, m, rtol=1e-15)
    np.testing.assert_allclose(opt.v, v, rtol=1e-15)


def test_adam_minimises_a_quadratic():
    c = np.array([3.0, -1.0, 0.5, 10.0])
    scale = np.array([1.0, 10.0, 0.1, 100.0])          # ill-conditioned: Adam is diagonal
    p = np.zeros(4)
    opt = dq.Adam(p, lr=0.05)
    for _ in range(3000):
        opt.step(scale * (p - c))                      # ∇ ½ Σ scale (p − c)²
    assert np.max(np.abs(p - c)) < 1e-3


def test_subnormal_flush_zeroes_only_tiny_moments():
    p = np.zeros(3)
    opt = dq.Adam(p, lr=1e-3, flush_every=1, flush_threshold=1e-30)
    opt.M[:] = [5e-320, -1e-31, 1e-20]
    opt.V[:] = [5e-320, 1e-31, 1e-20]
    opt.step(np.zeros(3))
    assert opt.M.tolist() == [0.0, 0.0, 1e-20 * 0.9]
    assert opt.V.tolist() == [0.0, 0.0, 1e-20 * 0.999]


def test_unflushed_moment_of_a_dead_unit_sticks_in_the_subnormals():
    p = np.zeros(1)
    opt = dq.Adam(p, lr=1e-3, flush_every=0)
    opt.step(np.ones(1))
    for _ in range(8000):                              # gradient exactly 0 afterwards
        opt.step(np.zeros(1))
    stuck = opt.M[0]
    assert 0.0 < stuck < np.finfo(float).tiny          # subnormal, not 0
    for _ in range(1000):
        opt.step(np.zeros(1))
    assert opt.M[0] == stuck                           # β1 · M rounds back to M: it never leaves


def test_replay_wraps_around_and_keeps_the_newest():
    buf = dq.ReplayBuffer(5, 2, 2, np.random.default_rng(0))
    for start in (0, 3, 6):                            # 9 transitions into 5 slots
        n = 3
        r = np.arange(start, start + n, dtype=float)
        buf.add(np.c_[r, r], np.zeros(n, int), r, np.c_[r, -r], np.zeros(n, bool))
    assert buf.size == 5 and buf.pos == 4
    stored = buf.stored()
    assert stored["reward"].tolist() == [5.0, 6.0, 7.0, 8.0, 4.0]   # slot 3 got transition 8
    np.testing.assert_array_equal(stored["next_obs"][:, 1], -stored["reward"])


def test_replay_samples_only_filled_slots_uniformly():
    buf = dq.ReplayBuffer(100, 1, 2, np.random.default_rng(0))
    n = 7
    r = np.arange(n, dtype=float) + 1.0
    buf.add(r[:, None], np.ones(n, int), r, r[:, None], np.zeros(n, bool))
    batch = buf.sample(7000)
    counts = np.bincount(batch["reward"].astype(int), minlength=n + 1)
    assert counts[0] == 0                              # never an empty (zero) slot
    assert counts[1:].min() > 850 and counts[1:].max() < 1150   # 1000 ± 4.8σ
    assert np.all(batch["action"] == 1)
    np.testing.assert_array_equal(batch["obs"][:, 0], batch["reward"])


def test_truncation_bootstraps_and_termination_does_not():
    cfg = dq.DQNConfig(seed=0, learning_starts=10**6, eval_every=0)
    _, agent = dq.train(envs.CartPole(), cfg, episodes=3)
    term = agent.buffer.stored()["terminated"]
    assert term.sum() == 3 and term[-1]                 # one termination per random episode
    _, agent = dq.train(envs.Pendulum(), cfg, episodes=2)
    term = agent.buffer.stored()["terminated"]
    assert agent.buffer.size == 400 and not term.any()  # 200-step truncations bootstrap


def test_short_cartpole_run_improves_return():
    cfg = dq.DQNConfig(seed=0)
    hist, agent = dq.train(envs.CartPole(), cfg, episodes=100)   # measured: 19.2 -> 157.2
    assert hist["return"][:10].mean() < 40
    assert dq.evaluate(agent, envs.CartPole(), 10, seed=123).mean() >= 120


def test_same_seed_gives_bitwise_identical_training():
    cfg = dq.DQNConfig(seed=3, learning_starts=100, eval_every=5)
    h1, a1 = dq.train(envs.CartPole(), cfg, episodes=25)
    h2, a2 = dq.train(envs.CartPole(), cfg, episodes=25)
    for key in ("return", "length", "loss", "epsilon", "eval_return"):
        assert np.array_equal(h1[key], h2[key], equal_nan=True), key
    assert np.array_equal(a1.online.params, a2.online.params)
    assert not np.isnan(h1["loss"][-1])
    h3, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=4, learning_starts=100, eval_every=5),
                     episodes=25)
    assert not np.array_equal(h1["return"], h3["return"])


def test_save_load_gives_same_greedy_actions(tmp_path):
    agent = _filled_agent(dq.DQNConfig(seed=5))
    for _ in range(20):
        agent.update()
    path = tmp_path / "agent.npz"
    agent.save(path)
    loaded = dq.DQNAgent.load(path)
    obs = np.random.default_rng(0).normal(size=(200, 4)) * 2
    a1 = [agent.greedy_action(o) for o in obs]
    a2 = [loaded.greedy_action(o) for o in obs]
    assert a1 == a2 and len(set(a1)) > 1
    assert np.array_equal(agent.online.params, loaded.online.params)
    assert loaded.config == agent.config


def test_reward_fn_rewards_are_what_reach_replay():
    seen = []

    def reward_fn(next_obs):
        seen.append(next_obs.copy())
        return 0.25 + np.arange(len(next_obs), dtype=float)

    cfg = dq.DQNConfig(seed=0, learning_starts=10**6, eval_every=0, reward_scale=2.0)
    hist, agent = dq.train(envs.CartPole(), cfg, episodes=4, reward_fn=reward_fn)
    expected = 2.0 * np.concatenate([0.25 + np.arange(len(s)) for s in seen])
    stored = agent.buffer.stored()
    np.testing.assert_array_equal(stored["reward"], expected)
    np.testing.assert_array_equal(stored["next_obs"], np.concatenate(seen))
    np.testing.assert_array_equal(hist["return"], hist["length"].astype(float))  # env: +1/step
    np.testing.assert_allclose(hist["imitation_return"],
                               [np.sum(0.25 + np.arange(len(s))) for s in seen])


def test_history_has_the_contract_keys_and_lengths():
    hist, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=1, eval_every=2), episodes=5)
    for key in ("return", "imitation_return", "length", "loss", "epsilon",
                "time_env", "time_act", "time_learn", "time_reward"):
        assert hist[key].shape == (5,), key
    assert np.isnan(hist["imitation_return"]).all()
    assert hist["eval_episode"].tolist() == [2, 4, 5]
    assert (hist["time_env"] > 0).all() and (hist["time_reward"] == 0).all()
    assert hist["epsilon"][0] == 1.0 and np.all(np.diff(hist["epsilon"]) < 0)


def test_gymnasium_env_trains_through_the_same_code_path():
    gym = pytest.importorskip("gymnasium", reason="Gymnasium is the test oracle env")
    env = gym.make("CartPole-v1", max_episode_steps=200)
    hist, agent = dq.train(env, dq.DQNConfig(seed=0, learning_starts=50), episodes=10)
    assert agent.obs_dim == 4 and agent.n_actions == 2
    assert hist["length"].sum() == agent.buffer.size
    assert np.isfinite(hist["loss"][-1])


@pytest.mark.parametrize("field,value", [("lr", 0.0), ("lr", -1e-3), ("buffer_size", 0),
                                         ("batch_size", 0), ("gamma", 1.5), ("gamma", -0.1),
                                         ("eps_start", 1.01), ("eps_end", -0.5),
                                         ("max_steps", 0), ("hidden", (64, 0)),
                                         ("loss", "l1"), ("adam_beta2", 1.0)])
def test_bad_config_values_raise_naming_the_field(field, value):
    with pytest.raises((ValueError, TypeError), match=field.split("_")[0]):
        dq.DQNConfig(**{field: value})


def test_batch_larger_than_buffer_raises():
    with pytest.raises(ValueError, match="batch_size.*buffer_size=100.*200"):
        dq.DQNConfig(buffer_size=100, batch_size=200)


def test_bad_observations_raise_naming_obs():
    agent = dq.DQNAgent(4, 2, dq.DQNConfig())
    with pytest.raises(ValueError, match=r"obs must have shape \(4,\).*\(3,\)"):
        agent.greedy_action(np.zeros(3))
    with pytest.raises(ValueError, match="obs must be finite"):
        agent.greedy_action(np.array([0.0, np.nan, 0.0, 0.0]))


def test_bad_reward_fn_output_raises_naming_reward_fn():
    cfg = dq.DQNConfig(seed=0, eval_every=0)
    with pytest.raises(ValueError, match=r"reward_fn must return shape \(\d+,\)"):
        dq.train(envs.CartPole(), cfg, episodes=1, reward_fn=lambda s: np.zeros(len(s) - 1))
    with pytest.raises(ValueError, match="reward_fn returned non-finite"):
        dq.train(envs.CartPole(), cfg, episodes=1,
                 reward_fn=lambda s: np.full(len(s), np.nan))
    with pytest.raises(TypeError, match="reward_fn must be callable"):
        dq.train(envs.CartPole(), cfg, episodes=1, reward_fn=3)
    with pytest.raises(ValueError, match="episodes must be an int >= 1, got 0"):
        dq.train(envs.CartPole(), cfg, episodes=0)


# =========================================================================================
# 3. smmotil.py, optimal-transport half
# =========================================================================================
POT_REASON = "POT (import ot) is the test-only oracle for sliced and 1D OT"
SCIPY_REASON = "scipy.optimize.linprog is the test-only exact-LP oracle"


def _rng(seed):
    return np.random.default_rng(seed)


def _pot():
    return pytest.importorskip("ot", reason=POT_REASON)


def _linprog():
    return pytest.importorskip("scipy.optimize", reason=SCIPY_REASON).linprog


def _lp_multimarginal(values, atom_weights, cost):
    """Exact min over the full coupling polytope of sum pi * cost(tuple); values: list of 1D arrays."""
    linprog = _linprog()
    shape = tuple(len(v) for v in values)
    grids = np.meshgrid(*values, indexing="ij")
    c = cost(np.stack(grids, axis=-1)).ravel()
    rows, rhs = [], []
    for p, w in enumerate(atom_weights):
        for i in range(shape[p]):
            mask = np.zeros(shape)
            idx = [slice(None)] * len(shape)
            idx[p] = i
            mask[tuple(idx)] = 1.0
            rows.append(mask.ravel())
            rhs.append(w[i])
    res = linprog(c, A_eq=np.array(rows), b_eq=np.array(rhs), bounds=(0, None), method="highs")
    assert res.status == 0
    return res.fun


def _problem(seed, n=40, m=40, d=3, K=25):
    rng = _rng(seed)
    return rng.normal(size=(n, d)), rng.normal(0.5, 1.5, size=(m, d)), sample_directions(K, d, rng)


# ---------------------------------------------------------------------------------------
# Sliced W2 against POT
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("n, m", [(40, 40), (37, 61), (200, 1000)])
def test_sliced_w2_squared_equals_pot_sliced_distance_squared(n, m):
    ot = _pot()
    X, Y, theta = _problem(1, n, m)
    ref = ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2) ** 2
    assert abs(sliced_w2_squared(X, Y, theta) - ref) <= 1e-10
    assert abs(sliced_w2_costs(X, Y, theta).sum() - ref) <= 1e-10


@pytest.mark.parametrize("n, m", [(30, 30), (23, 50)])
def test_sum_of_sliced_w2_costs_equals_sw2_squared(n, m):
    X, Y, theta = _problem(2, n, m)
    c = sliced_w2_costs(X, Y, theta)
    assert c.shape == (n,)
    assert np.all(c >= 0)
    assert abs(c.sum() - sliced_w2_squared(X, Y, theta)) <= 1e-12


@pytest.mark.parametrize("m", [33, 47])
def test_sliced_w2_costs_equal_direction_mean_of_pot_plan_rows(m):
    ot = _pot()
    X, Y, theta = _problem(31, 33, m)
    u, v = theta @ X.T, theta @ Y.T
    ref = np.mean([(ot.emd_1d(u[k], v[k]) * (u[k][:, None] - v[k][None, :]) ** 2).sum(axis=1)
                   for k in range(theta.shape[0])], axis=0)
    assert np.max(np.abs(sliced_w2_costs(X, Y, theta) - ref)) <= 1e-12


def test_1d_costs_sum_equals_pot_emd2_1d_per_direction():
    ot = _pot()
    X, Y, theta = _problem(3, 33, 47)
    u, v = theta @ X.T, theta @ Y.T  # (K, n), (K, m)
    ours = w2_1d_costs(u, v).sum(axis=1)
    ref = np.array([ot.emd2_1d(u[k], v[k]) for k in range(theta.shape[0])])
    assert np.max(np.abs(ours - ref)) <= 1e-10


def test_weighted_1d_costs_sum_equals_pot_emd2_1d():
    ot = _pot()
    rng = _rng(4)
    x, y = rng.normal(size=(6, 9)), rng.normal(size=(6, 5))
    a, b = rng.dirichlet(np.ones(9)), rng.dirichlet(np.ones(5))
    ours = w2_1d_costs(x, y, a, b).sum(axis=1)
    ref = np.array([ot.emd2_1d(x[k], y[k], a, b) for k in range(6)])
    assert np.max(np.abs(ours - ref)) <= 1e-10


@pytest.mark.parametrize("weighted", [False, True])
def test_1d_per_atom_costs_equal_rows_of_pot_monotone_plan(weighted):
    ot = _pot()
    rng = _rng(5)
    x, y = rng.normal(size=11), rng.normal(size=7)
    a = rng.dirichlet(np.ones(11)) if weighted else np.full(11, 1 / 11)
    b = rng.dirichlet(np.ones(7)) if weighted else np.full(7, 1 / 7)
    G = ot.emd_1d(x, y, a, b)  # (n, m) unique optimal plan (distinct atoms, strictly convex cost)
    ref = (G * (x[:, None] - y[None, :]) ** 2).sum(axis=1)
    ours = w2_1d_costs(x, y, a, b) if weighted else w2_1d_costs(x, y)
    assert np.max(np.abs(ours - ref)) <= 1e-12


def test_weighted_1d_costs_sum_equals_exact_lp():
    rng = _rng(6)
    x, y = rng.normal(size=4), rng.normal(size=3)
    a, b = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(3))
    ref = _lp_multimarginal([x, y], [a, b], lambda t: (t[..., 0] - t[..., 1]) ** 2)
    assert abs(w2_1d_costs(x, y, a, b).sum() - ref) <= 1e-9


def test_equal_size_1d_costs_sum_equals_bruteforce_over_permutations():
    rng = _rng(7)
    x, y = rng.normal(size=6), rng.normal(size=6)
    ref = min(np.mean((x - y[list(p)]) ** 2) for p in itertools.permutations(range(6)))
    assert abs(w2_1d_costs(x, y).sum() - ref) <= 1e-12


def test_d1_sliced_w2_equals_exact_1d_ot():
    rng = _rng(8)
    X, Y = rng.normal(size=(5, 1)), rng.normal(2.0, 1.0, size=(5, 1))
    ref = min(np.mean((X[:, 0] - Y[list(p), 0]) ** 2) for p in itertools.permutations(range(5)))
    for theta in (np.array([[1.0]]), np.array([[-1.0], [1.0]])):
        assert abs(sliced_w2_squared(X, Y, theta) - ref) <= 1e-12
        assert abs(sliced_w2_costs(X, Y, theta).sum() - ref) <= 1e-12


def test_agent_equal_to_single_expert_gets_zero_cost():
    X, _, theta = _problem(9, 25, 25)
    assert np.max(sliced_w2_costs(X, X, theta)) == 0.0
    assert np.max(sliced_mw2_costs(X, [X], theta, part="tuple")) == 0.0
    assert np.max(sliced_mw2_costs(X, [X], theta, part="agent")) == 0.0
    # three copies: the barycenter (x + x + x) / 3 rounds, so zero up to float rounding squared
    assert np.max(barycenter_w2_costs(X, [X, X, X], theta)) <= 1e-30


@pytest.mark.parametrize("m", [30, 45])
def test_costs_are_permutation_equivariant_in_agent_time_order(m):
    X, Y, theta = _problem(10, 30, m)
    experts = [Y, _rng(11).normal(size=(m, 3))]
    perm = _rng(12).permutation(30)
    for f in (lambda A: sliced_w2_costs(A, Y, theta),
              lambda A: sliced_mw2_costs(A, experts, theta, part="tuple"),
              lambda A: sliced_mw2_costs(A, experts, theta, part="agent")):
        assert np.max(np.abs(f(X[perm]) - f(X)[perm])) <= 1e-15


def test_sample_directions_are_unit_and_isotropic():
    theta = sample_directions(20000, 3, _rng(13))
    assert np.max(np.abs(np.linalg.norm(theta, axis=1) - 1.0)) <= 1e-15
    # E[theta theta^T] = I / d for the uniform law on the sphere; 20000 draws: sd ~ 0.002
    assert np.max(np.abs(theta.T @ theta / 20000 - np.eye(3) / 3)) <= 0.01


def test_sample_directions_are_reproducible_from_a_seed():
    a = sample_directions(5, 4, np.random.default_rng(np.random.SeedSequence(3)))
    b = sample_directions(5, 4, np.random.default_rng(np.random.SeedSequence(3)))
    assert np.array_equal(a, b)


# ---------------------------------------------------------------------------------------
# Concatenate and subsample (SCOTIL, Sec. 3.1)
# ---------------------------------------------------------------------------------------


def test_concatenate_and_subsample_draws_distinct_pool_rows():
    rng = _rng(14)
    demos = [rng.normal(size=(T, 2)) for T in (7, 12, 5)]
    s = concatenate_and_subsample(demos, 20, _rng(15))
    pool = np.concatenate(demos)
    hits = (s[:, None, :] == pool[None, :, :]).all(axis=2)  # (20, 24)
    assert s.shape == (20, 2)
    assert np.all(hits.sum(axis=1) == 1)  # each drawn row is one pool row
    assert len(set(np.argmax(hits, axis=1))) == 20  # no pool row twice


def test_concatenate_and_subsample_with_replacement_may_exceed_pool():
    demos = [np.zeros((3, 2)), np.ones((2, 2))]
    s = concatenate_and_subsample(demos, 50, _rng(16), replace=True)
    assert s.shape == (50, 2)
    assert 0 < s[:, 0].sum() < 50


def test_concatenate_and_subsample_rejects_more_atoms_than_pool():
    with pytest.raises(ValueError, match=r"n_atoms must be <= the pooled number of states 5.*got 6"):
        concatenate_and_subsample([np.zeros((3, 2)), np.ones((2, 2))], 6, _rng(0))


# ---------------------------------------------------------------------------------------
# One-dimensional multi-marginal (Eq. 3)
# ---------------------------------------------------------------------------------------


def test_barycentric_cost_equals_half_weighted_pairwise_squares():
    rng = _rng(17)
    x, lam = rng.normal(size=(10, 4)), rng.dirichlet(np.ones(4))
    pair = 0.5 * np.einsum("i,j,nij->n", lam, lam, (x[:, :, None] - x[:, None, :]) ** 2)
    assert np.max(np.abs(barycentric_cost(x, lam) - pair)) <= 1e-14


@pytest.mark.parametrize("sizes", [(2, 2), (3, 2), (2, 3, 4), (4, 4, 4), (3, 4, 2)])
@pytest.mark.parametrize("uniform", [True, False])
def test_comonotone_multimarginal_cost_equals_exact_lp(sizes, uniform):
    rng = _rng(sum(sizes) + 10 * uniform)
    values = [rng.normal(size=n) for n in sizes]
    lam = np.full(len(sizes), 1 / len(sizes)) if uniform else rng.dirichlet(np.ones(len(sizes)))
    ref = _lp_multimarginal(values, [np.full(n, 1 / n) for n in sizes], lambda t: barycentric_cost(t, lam))
    assert abs(multimarginal_cost(values, lam) - ref) <= 1e-9


@pytest.mark.parametrize("sizes", [(9, 9, 9), (5, 8, 13, 3)])
def test_multimarginal_cost_equals_half_weighted_pairwise_pot_w2(sizes):
    ot = _pot()
    rng = _rng(18)
    values = [rng.normal(p, 1.0, size=n) for p, n in enumerate(sizes)]
    lam = rng.dirichlet(np.ones(len(sizes)))
    ref = 0.5 * sum(lam[i] * lam[j] * ot.emd2_1d(values[i], values[j])
                    for i in range(len(sizes)) for j in range(len(sizes)))
    assert abs(multimarginal_cost(values, lam) - ref) <= 1e-10


# ---------------------------------------------------------------------------------------
# Sliced multi-marginal and SMMOTIL (Eq. 4, 6)
# ---------------------------------------------------------------------------------------


def _smmotil_problem(seed, lengths, n=None, d=3, K=20):
    rng = _rng(seed)
    n = lengths[0] if n is None else n
    experts = [rng.normal(0.3 * p, 1.0 + 0.1 * p, size=(T, d)) for p, T in enumerate(lengths)]
    return rng.normal(size=(n, d)), experts, sample_directions(K, d, rng)


@pytest.mark.parametrize("lengths, n", [((30,) * 5, 30), ((30, 17, 44), 30), ((25,) * 4, 13)])
@pytest.mark.parametrize("uniform", [True, False])
def test_sum_of_tuple_costs_equals_smw2_squared(lengths, n, uniform):
    agent, experts, theta = _smmotil_problem(19, lengths, n)
    lam = None if uniform else _rng(20).dirichlet(np.ones(len(lengths) + 1))
    C = sliced_mw2_costs(agent, experts, theta, lam, part="tuple")
    assert C.shape == (n,)
    assert np.all(C >= 0)
    assert abs(C.sum() - sliced_mw2_squared([agent, *experts], theta, lam)) <= 1e-12


@pytest.mark.parametrize("lengths", [(20, 20, 20), (20, 11, 31)])
def test_sliced_mw2_squared_equals_half_weighted_pairwise_pot_sw2(lengths):
    ot = _pot()
    agent, experts, theta = _smmotil_problem(21, lengths)
    measures = [agent, *experts]
    lam = _rng(22).dirichlet(np.ones(len(measures)))
    ref = 0.5 * sum(lam[i] * lam[j] * ot.sliced_wasserstein_distance(measures[i], measures[j],
                                                                      projections=theta.T, p=2) ** 2
                    for i in range(len(measures)) for j in range(len(measures)))
    assert abs(sliced_mw2_squared(measures, theta, lam) - ref) <= 1e-10


@pytest.mark.parametrize("lengths, n", [((30, 30, 30), 30), ((30, 17, 44), 23)])
@pytest.mark.parametrize("uniform", [True, False])
def test_smw2_minus_agent_part_does_not_depend_on_agent(lengths, n, uniform):
    agent, experts, theta = _smmotil_problem(23, lengths, n)
    other = _rng(24).normal(2.0, 0.5, size=agent.shape)
    lam = None if uniform else _rng(25).dirichlet(np.ones(len(lengths) + 1))
    rest = [sliced_mw2_squared([a, *experts], theta, lam) - sliced_mw2_costs(a, experts, theta, lam, "agent").sum()
            for a in (agent, other)]
    assert abs(rest[0] - rest[1]) <= 1e-12
    # and the agent part genuinely changed, so the check above can fail
    assert abs(sliced_mw2_squared([agent, *experts], theta, lam) - sliced_mw2_squared([other, *experts], theta, lam)) > 0.1


@pytest.mark.parametrize("lengths, n", [((30, 30, 30, 30), 30), ((30, 17, 44), 23)])
def test_barycenter_identity_smw2_is_scaled_sw2_to_expert_barycenter_plus_constant(lengths, n):
    agent, experts, theta = _smmotil_problem(26, lengths, n)
    lam = _rng(27).dirichlet(np.ones(len(lengths) + 1))
    la = lam[0]
    bary = barycenter_w2_costs(agent, experts, theta, lam)
    assert np.max(np.abs(la * (1 - la) * bary - sliced_mw2_costs(agent, experts, theta, lam, "agent"))) <= 1e-15
    # oracle barycenter per direction: quantile average of the experts on their merged breakpoints
    omega = lam[1:] / (1 - la)
    cums = [np.arange(1, T + 1) / T for T in lengths]
    q = np.unique(np.concatenate(cums))
    w = np.diff(q, prepend=0.0)
    ranks = [np.searchsorted(c, q) for c in cums]
    K = theta.shape[0]
    b = sum(o * np.sort(theta @ e.T, axis=1)[:, r] for o, e, r in zip(omega, experts, ranks))  # (K, L)
    u = theta @ agent.T
    ref = np.mean([w2_1d_costs(u[k], b[k], y_weights=w) for k in range(K)], axis=0)
    assert np.max(np.abs(bary - ref)) <= 1e-12
    resid = sliced_mw2_squared([agent, *experts], theta, lam) - la * (1 - la) * ref.sum()
    other = agent[::-1] * 2.0 + 1.0
    u2 = theta @ other.T
    ref2 = np.mean([w2_1d_costs(u2[k], b[k], y_weights=w).sum() for k in range(K)])
    resid2 = sliced_mw2_squared([other, *experts], theta, lam) - la * (1 - la) * ref2
    assert abs(resid - resid2) <= 1e-12


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_unequal_length_costs_equal_common_quantile_grid_oracle(part):
    # lengths 6 (agent), 4, 3: every quantile function is constant on the 12 cells of width 1/12
    agent, experts, theta = _smmotil_problem(32, (4, 3), 6)
    lam = np.array([0.2, 0.5, 0.3])
    ref = np.zeros(6)
    for k in range(theta.shape[0]):
        u = theta[k] @ agent.T
        xs = [np.sort(theta[k] @ e.T) for e in experts]
        for cell in range(12):
            q = (cell + 0.5) / 12
            t = np.argsort(u)[int(q * 6)]  # agent state at this quantile
            tup = np.array([u[t]] + [x[int(q * len(x))] for x in xs])
            if part == "tuple":
                c = barycentric_cost(tup, lam)
            else:
                b = lam[1:] @ tup[1:] / (1 - lam[0])
                c = lam[0] * (1 - lam[0]) * (tup[0] - b) ** 2
            ref[t] += c / 12 / theta.shape[0]
    assert np.max(np.abs(sliced_mw2_costs(agent, experts, theta, lam, part) - ref)) <= 1e-14


def test_two_measure_tuple_costs_are_quarter_of_sliced_w2_costs():
    agent, experts, theta = _smmotil_problem(28, (26,), 19)
    # two measures, lambda = (1/2, 1/2): c = lambda_0 lambda_1 (u - x)^2, same coupling as SW2
    C = sliced_mw2_costs(agent, experts, theta)
    assert np.max(np.abs(C - 0.25 * sliced_w2_costs(agent, experts[0], theta))) <= 1e-15


def test_uniform_agent_weight_factor_is_p_over_p_plus_one_squared():
    agent, experts, theta = _smmotil_problem(29, (15,) * 5)
    ratio = sliced_mw2_costs(agent, experts, theta, part="agent") / barycenter_w2_costs(agent, experts, theta)
    assert np.max(np.abs(ratio - 5 / 36)) <= 1e-12


# ---------------------------------------------------------------------------------------
# Rewards and standardisation
# ---------------------------------------------------------------------------------------


def test_cost_to_reward_is_alpha_exp_minus_beta_n_cost():
    c = np.array([0.0, 0.005, 0.05])
    r = cost_to_reward(c, n=200, alpha=2.0, beta=0.5)
    assert np.max(np.abs(r - 2.0 * np.exp(-0.5 * 200 * c))) <= 1e-15
    assert r[0] == 2.0 and np.all(np.diff(r) < 0)


def test_cost_to_reward_defaults_are_documented_constants():
    assert (smmotil.REWARD_ALPHA, smmotil.REWARD_BETA) == (1.0, 1.0)
    assert cost_to_reward(np.array([0.01]), n=100)[0] == pytest.approx(np.exp(-1.0), abs=1e-15)


def test_cost_to_reward_beta_zero_is_constant_control():
    assert np.array_equal(cost_to_reward(np.array([0.0, 3.0]), n=10, beta=0.0), np.array([1.0, 1.0]))


def test_standardizer_gives_zero_mean_unit_std_on_pooled_experts():
    rng = _rng(30)
    demos = [rng.normal(5.0, 3.0, size=(40, 3)), rng.normal(-2.0, 0.1, size=(70, 3))]
    z = Standardizer.fit(demos).transform(np.concatenate(demos))
    assert np.max(np.abs(z.mean(axis=0))) <= 1e-12
    assert np.max(np.abs(z.std(axis=0) - 1.0)) <= 1e-12


def test_standardizer_floors_constant_coordinate_and_reports_it():
    demos = [np.column_stack([np.arange(5.0), np.full(5, 2.0)])]
    s = Standardizer.fit(demos, std_floor=1e-3)
    assert np.array_equal(s.floored, [False, True])
    z = s.transform(np.array([[2.0, 2.5]]))
    assert z[0, 0] == 0.0 and z[0, 1] == pytest.approx(500.0, abs=1e-9)


# ---------------------------------------------------------------------------------------
# Bad input: a clear error naming the argument, expected and given
# ---------------------------------------------------------------------------------------

_X = np.zeros((4, 3))
_TH = np.eye(3)
_BAD = [
    (lambda: sliced_w2_costs(_X, np.zeros((4, 2)), _TH), ValueError, r"expert must have d = 3 columns.*\(4, 2\)"),
    (lambda: sliced_w2_costs(_X, _X, np.eye(2)), ValueError, r"agent must have d = 2 columns.*\(4, 3\)"),
    (lambda: sliced_w2_costs(np.zeros((0, 3)), _X, _TH), ValueError, r"agent must have shape \(n, d\).*\(0, 3\)"),
    (lambda: sliced_w2_costs(_X, np.zeros(3), _TH), ValueError, r"expert must have shape \(n, d\).*\(3,\)"),
    (lambda: sliced_w2_costs(np.full((4, 3), np.nan), _X, _TH), ValueError, r"agent must contain only finite.*12"),
    (lambda: sliced_w2_squared(_X, np.full((4, 3), np.inf), _TH), ValueError, r"expert must contain only finite"),
    (lambda: sliced_w2_costs(_X, _X, 2 * _TH), ValueError, r"theta rows must be unit vectors.*2\.0"),
    (lambda: sliced_w2_costs(_X, _X, np.zeros((0, 3))), ValueError, r"theta must have shape \(K, d\) with K >= 1"),
    (lambda: sliced_w2_costs(_X.astype(complex), _X, _TH), TypeError, r"agent must be an array of real numbers.*complex"),
    (lambda: sample_directions(0, 3, _rng(0)), ValueError, r"K must be >= 1, got 0"),
    (lambda: sample_directions(2.5, 3, _rng(0)), TypeError, r"K must be an integer, got float 2.5"),
    (lambda: sample_directions(3, 3, 0), TypeError, r"rng must be a numpy.random.Generator, got int"),
    (lambda: sliced_mw2_costs(_X, [], _TH), ValueError, r"experts must contain at least one expert array"),
    (lambda: sliced_mw2_costs(_X, _X, _TH), ValueError, r"experts must be a list.*shape \(4, 3\)"),
    (lambda: sliced_mw2_costs(_X, [_X, np.zeros((4, 2))], _TH), ValueError, r"experts\[1\] must have d = 3"),
    (lambda: sliced_mw2_costs(_X, [_X], _TH, weights=[0.5, 0.6]), ValueError, r"weights must sum to 1.*1\.1"),
    (lambda: sliced_mw2_costs(_X, [_X], _TH, weights=[1.5, -0.5]), ValueError, r"weights must be >= 0.*-0\.5"),
    (lambda: sliced_mw2_costs(_X, [_X], _TH, weights=[1.0]), ValueError, r"weights must have shape \(2,\).*\(1,\)"),
    (lambda: sliced_mw2_costs(_X, [_X], _TH, part="expert"), ValueError, r"part must be 'tuple' or 'agent'.*'expert'"),
    (lambda: sliced_mw2_costs(_X, [_X], _TH, [1.0, 0.0], "agent"), ValueError, r"weights\[0\].*must be < 1.*1\.0"),
    (lambda: barycenter_w2_costs(_X, [_X], _TH, [1.0, 0.0]), ValueError, r"weights\[0\].*must be < 1"),
    (lambda: sliced_mw2_squared([_X], _TH), ValueError, r"measures must contain at least 2 measures, got 1"),
    (lambda: multimarginal_cost([np.zeros(3), np.zeros(0)]), ValueError, r"measures\[1\] must have shape.*\(0,\)"),
    (lambda: w2_1d_costs(np.zeros(3), np.zeros(2), x_weights=[0.5, 0.5]), ValueError, r"x_weights must have shape \(3,\)"),
    (lambda: w2_1d_costs(np.zeros((2, 3)), np.zeros((3, 3))), ValueError, r"y must have leading shape \(2,\).*\(3, 3\)"),
    (lambda: concatenate_and_subsample([], 3, _rng(0)), ValueError, r"demonstrations must contain at least one"),
    (lambda: concatenate_and_subsample([_X, np.zeros((2, 2))], 3, _rng(0)), ValueError, r"demonstrations\[1\] must have d = 3"),
    (lambda: cost_to_reward(np.array([-1e-3]), 10), ValueError, r"costs must be >= 0.*-0\.001"),
    (lambda: cost_to_reward(np.array([0.1]), 10, alpha=0.0), ValueError, r"alpha must be finite and > 0, got 0\.0"),
    (lambda: cost_to_reward(np.array([0.1]), 0), ValueError, r"n must be >= 1, got 0"),
    (lambda: Standardizer.fit([]), ValueError, r"demonstrations must contain at least one"),
    (lambda: Standardizer.fit([_X]).transform(np.zeros((2, 2))), ValueError, r"states must have shape \(n, 3\).*\(2, 2\)"),
    (lambda: Standardizer(np.zeros(2), -np.ones(2)), ValueError, r"std must be >= 0, got minimum -1\.0"),
]


@pytest.mark.parametrize("call, exc, match", _BAD)
def test_bad_input_raises_error_naming_argument_expected_and_given(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


# =========================================================================================
# 4. smmotil.py, the experiment runner
# =========================================================================================
def _random_expert_set(setting, steps=40, seed=0):
    """Short random-policy demonstrations of the five experts: fast stand-ins for tests."""
    rng = np.random.default_rng(seed)
    env_name, _ = smmotil.SETTINGS[setting]
    states, meta = [], []
    for params in smmotil.expert_params(setting):
        env = envs.make(env_name, max_steps=steps, **params)
        states.append(dq.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                                 int(rng.integers(1000)))[0])
        meta.append({"params": params})
    return smmotil.ExpertSet(setting, tuple(states), tuple(meta))


class _CountingExecutor(concurrent.futures.ThreadPoolExecutor):
    """Any Executor works; this one also counts what it is asked to compute."""

    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        self.submitted.append(args[0][:3])
        return super().submit(fn, *args, **kwargs)


_TINY = smmotil.ExperimentConfig(episodes=3, final_window=2, bootstrap_samples=200)


def _tiny_run(tmp_path, executor, expert_sets, methods=("scotil", "smmotil", "random")):
    return smmotil.run_experiment(["pendulum-length"], methods, seeds=2, executor=executor,
                                  results_dir=tmp_path, config=_TINY, expert_sets=expert_sets,
                                  progress=lambda line: None)


def test_tiny_experiment_writes_every_run_summary_and_figures(tmp_path):
    sets = {"pendulum-length": _random_expert_set("pendulum-length")}
    with _CountingExecutor() as ex:
        summary = _tiny_run(tmp_path, ex, sets)
    assert len(ex.submitted) == 6
    assert sorted(p.name for p in tmp_path.glob("*__seed*.npz")) == sorted(
        [f"pendulum-length__{m}__seed{s:03d}.npz" for m in ("scotil", "smmotil") for s in (0, 1)]
        + [f"Pendulum__random__seed{s:03d}.npz" for s in (0, 1)])
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["settings"]["pendulum-length"]["methods"].keys() == {"scotil", "smmotil", "random"}
    assert (tmp_path / "figure3.png").stat().st_size > 1000
    assert (tmp_path / "figure3_pendulum-length.png").stat().st_size > 1000
    curve = summary["settings"]["pendulum-length"]["methods"]["smmotil"]["curve_mean"]
    assert len(curve) == _TINY.episodes and np.all(np.isfinite(curve))
    entry = summary["settings"]["pendulum-length"]
    for key in ("smmotil_minus_scotil", "smmotil_minus_scotil_whole_run"):
        assert entry[key]["ci_low"] <= entry[key]["difference"] <= entry[key]["ci_high"]
    scotil = entry["methods"]["scotil"]
    saved = [np.load(tmp_path / f"pendulum-length__scotil__seed{s:03d}.npz")["return"] for s in (0, 1)]
    assert np.isclose(scotil["whole_run_mean"], np.mean([np.mean(r) for r in saved]), rtol=1e-12)


def test_resume_recomputes_only_missing_or_corrupt_runs(tmp_path):
    sets = {"pendulum-length": _random_expert_set("pendulum-length")}
    with _CountingExecutor() as ex:
        first = _tiny_run(tmp_path, ex, sets)
    with _CountingExecutor() as ex:
        again = _tiny_run(tmp_path, ex, sets)
    assert ex.submitted == []
    assert again["settings"] == first["settings"]
    (tmp_path / "pendulum-length__smmotil__seed001.npz").unlink()
    (tmp_path / "pendulum-length__scotil__seed000.npz").write_bytes(b"not an npz file")
    with _CountingExecutor() as ex:
        resumed = _tiny_run(tmp_path, ex, sets)
    assert sorted(ex.submitted) == [("pendulum-length", "scotil", 0), ("pendulum-length", "smmotil", 1)]
    assert resumed["settings"] == first["settings"]


def test_saved_run_with_other_config_is_recomputed(tmp_path):
    sets = {"pendulum-length": _random_expert_set("pendulum-length")}
    with _CountingExecutor() as ex:
        _tiny_run(tmp_path, ex, sets, methods=("scotil",))
    other = smmotil.dataclasses.replace(_TINY, reward_beta=2.0)
    with _CountingExecutor() as ex:
        smmotil.run_experiment(["pendulum-length"], ["scotil"], seeds=2, executor=ex,
                               results_dir=tmp_path, config=other, expert_sets=sets,
                               progress=lambda line: None)
    assert len(ex.submitted) == 2


def test_changing_only_other_runs_inputs_recomputes_nothing(tmp_path):
    sets = {"pendulum-length": _random_expert_set("pendulum-length")}
    with _CountingExecutor() as ex:
        _tiny_run(tmp_path, ex, sets, methods=("scotil", "random"))
    # the constant reward is an input of the constant control only; windows feed the summary
    other = smmotil.dataclasses.replace(_TINY, constant_reward=0.9, final_window=1)
    with _CountingExecutor() as ex:
        smmotil.run_experiment(["pendulum-length"], ["scotil", "random"], seeds=2, executor=ex,
                               results_dir=tmp_path, config=other, expert_sets=sets,
                               progress=lambda line: None)
    assert ex.submitted == []


def test_same_seed_gives_the_same_curve_bit_for_bit():
    sets = _random_expert_set("cartpole-length")
    a = smmotil.run_single("cartpole-length", "smmotil", 3, _TINY, sets)
    b = smmotil.run_single("cartpole-length", "smmotil", 3, _TINY, sets)
    assert np.array_equal(a["return"], b["return"])
    assert np.array_equal(a["imitation_return"], b["imitation_return"])


@pytest.mark.parametrize("method", smmotil.METHODS)
def test_rewards_in_replay_are_imitation_rewards_not_environment_rewards(method):
    sets = _random_expert_set("pendulum-length")
    config = smmotil.dataclasses.replace(_TINY, episodes=2)
    history, agent = smmotil.imitate(method, "pendulum-length", 0, config, sets)
    stored = agent.buffer.stored()["reward"]
    assert len(stored) == int(history["length"].sum()) == 400
    # Pendulum's true reward is <= 0 on every step; the imitation rewards are in (0, alpha]
    assert np.all(history["return"] < 0)
    assert np.all((stored > 0) & (stored <= config.reward_alpha))
    assert np.isclose(stored.sum(), history["imitation_return"].sum(), rtol=1e-12)


def test_a_crashing_run_is_reported_and_does_not_lose_the_others(tmp_path):
    bad = _random_expert_set("pendulum-length")
    bad = smmotil.ExpertSet(bad.setting, (bad.states[0][:, :2],) + bad.states[1:], bad.meta)
    with pytest.raises(RuntimeError, match=r"pendulum-length', 'scotil', 0"):
        _tiny_run(tmp_path, _CountingExecutor(), {"pendulum-length": bad},
                  methods=("scotil", "random"))
    assert len(list(tmp_path.glob("Pendulum__random__seed*.npz"))) == 2


def test_cached_expert_demonstrations_load_and_match_table_1():
    for setting in smmotil.SETTINGS:
        if not smmotil.expert_file(setting).exists():
            pytest.skip(f"no cached demonstrations for {setting} in data/")
        expert_set = smmotil.load_experts(setting)
        assert [m["params"] for m in expert_set.meta] == list(smmotil.expert_params(setting))
        for s, m in zip(expert_set.states, expert_set.meta):
            assert len(s) == m["demo_length"]


def test_demonstration_file_with_wrong_dimension_is_rejected(tmp_path):
    sets = _random_expert_set("cartpole-mass")
    smmotil.save_experts(sets, tmp_path)
    assert smmotil.load_experts("cartpole-mass", tmp_path).digest() == sets.digest()
    broken = smmotil.ExpertSet(sets.setting, (sets.states[0][:, :3],) + sets.states[1:], sets.meta)
    smmotil.save_experts(broken, tmp_path)
    with pytest.raises(ValueError, match=r"states_0 must have shape \(T >= 1, 4\)"):
        smmotil.load_experts("cartpole-mass", tmp_path)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"settings": ["pendulum-size"]}, ValueError, "setting must be one of"),
    ({"methods": ["gail"]}, ValueError, "method must be one of"),
    ({"seeds": 0}, ValueError, "seeds must be >= 1, got 0"),
    ({"seeds": [1, -2]}, ValueError, "seeds must be >= 0, got -2"),
    ({"episodes": 2.5}, TypeError, "episodes must be an integer, got float 2.5"),
])
def test_run_experiment_rejects_bad_arguments(tmp_path, kwargs, error, match):
    args = {"settings": ["pendulum-length"], "methods": ["random"], "seeds": 1,
            "results_dir": tmp_path, "config": _TINY, "progress": lambda line: None, **kwargs}
    with pytest.raises(error, match=match):
        smmotil.run_experiment(**args)


def test_run_experiment_rejects_unwritable_results_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="cannot be written"):
        smmotil.run_experiment(["pendulum-length"], ["random"], 1, results_dir=blocker / "sub",
                               config=_TINY, progress=lambda line: None)


def test_cli_rejects_bad_option_values_as_usage_errors(capsys):
    with pytest.raises(SystemExit) as exit_info:
        smmotil.main(["--seeds", "0", "--methods", "random"])
    assert exit_info.value.code == 2
    assert "seeds must be >= 1, got 0" in capsys.readouterr().err


def test_moving_average_is_the_trailing_mean():
    x = np.array([1.0, 3.0, 5.0, 7.0])
    assert np.allclose(smmotil.moving_average(x, 2), [1.0, 2.0, 4.0, 6.0])


def test_bootstrap_interval_covers_a_known_difference():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 0.1, 50), rng.normal(0.0, 0.1, 50)
    out = smmotil.bootstrap_difference(a, b, 2000, 0.95, np.random.default_rng(1))
    assert out["ci_low"] < out["difference"] < out["ci_high"]
    assert 0.9 < out["ci_low"] and out["ci_high"] < 1.1
    assert out["welch_t"] > 30 and 90 < out["welch_df"] < 99


# =========================================================================================
# 5. benchmarks.py and experiments.ipynb
# =========================================================================================
_REPO = Path(__file__).resolve().parent


def test_benchmark_table_has_a_finite_positive_ratio_for_every_measured_peer():
    import benchmarks

    rows = benchmarks.run(tiny=True)
    items = [r["item"] for r in rows]
    assert len(items) == len(set(items)) >= 10
    for r in rows:
        assert set(r) == {"item", "ours_us", "peer_us", "ratio", "target", "meets", "note"}
        assert math.isfinite(r["ours_us"]) and r["ours_us"] > 0
        if r["peer_us"] is None:
            assert r["ratio"] is None and r["note"].startswith("skipped")
        else:
            assert math.isfinite(r["ratio"]) and r["ratio"] > 0
            assert math.isclose(r["ratio"], r["peer_us"] / r["ours_us"], rel_tol=1e-12)
    assert len(benchmarks.format_table(rows).splitlines()) == len(rows) + 1


def test_notebook_runs_in_quick_mode_without_a_cell_error():
    nbformat = pytest.importorskip("nbformat", reason="nbformat runs the notebook in the tests")
    nbclient = pytest.importorskip("nbclient", reason="nbclient runs the notebook in the tests")
    pytest.importorskip("ipykernel", reason="the notebook needs a real Jupyter kernel")
    nb = nbformat.read(_REPO / "experiments.ipynb", as_version=4)
    switch = next(c for c in nb.cells if c.cell_type == "code")
    assert "QUICK = False" in switch.source
    switch.source = switch.source.replace("QUICK = False", "QUICK = True", 1)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(_REPO)}})
    client.execute()  # raises CellExecutionError naming the cell on any error
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 8
