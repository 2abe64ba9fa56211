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

import itertools
import math

import numpy as np
import pytest

from envs import PAPER_EXPERTS, CartPole, Pendulum, expert_params, make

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
