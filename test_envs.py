"""Tests of envs.py: agreement with Gymnasium step by step, Gymnasium's own checker and
wrappers, spaces, seeding, rendering, bad input."""

import math
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

import envs
from envs import CartPole, PAPER_EXPERTS, Pendulum, expert_params, make

_ENV_TOL = 1e-9
_ENV_GYM_REASON = "gymnasium is the test-only oracle for the physics (pip install gymnasium)"
# Torques beyond ±2 exercise Gymnasium's actuator clip.
_ENV_WIDE_TORQUES = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


def _env_all_params(name):
    """Agent plus the ten experts of Table 1 for ``name``, as constructor kwargs, plus the
    agent under other gravity (and, for CartPole, another pole mass): every parameter
    reaches the dynamics with a non-default value."""
    experts = PAPER_EXPERTS[name]["experts"]
    out = [dict(PAPER_EXPERTS[name]["agent"])]
    for varied in experts:
        out.extend(expert_params(name, varied))
    out.append({**PAPER_EXPERTS[name]["agent"], "gravity": 9.81 if name == "Pendulum" else 12.0})
    if name == "CartPole":
        out.append({**PAPER_EXPERTS[name]["agent"], "masspole": 0.5})
    return out


def _env_ids(params_list):
    return ["-".join(f"{k}={v}" for k, v in p.items()) for p in params_list]


_ENV_PENDULUM_PARAMS = _env_all_params("Pendulum")
_ENV_CARTPOLE_PARAMS = _env_all_params("CartPole")


# ----------------------------------------------------------------------------------------
# Gymnasium oracles
# ----------------------------------------------------------------------------------------

def _env_old_gym_pendulum_v0_class():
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


def _env_gym_pendulum(gym, length, mass, version, gravity=10.0):
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    cls = PendulumEnv if version == "v1" else _env_old_gym_pendulum_v0_class()
    raw = cls(g=gravity)
    raw.l = length   # PendulumEnv reads l and m on every step: nothing derived to refresh
    raw.m = mass
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def _env_gym_cartpole(gym, length, masscart, masspole=0.1, gravity=9.8):
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    raw = CartPoleEnv()
    raw.length = length
    raw.masscart = masscart
    raw.masspole = masspole
    raw.gravity = gravity
    # CartPoleEnv caches these in __init__; without this the assignments above are stale
    raw.total_mass = raw.masspole + raw.masscart
    raw.polemass_length = raw.masspole * raw.length
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def _env_compare_pendulum_episodes(gym, params, version, n_episodes=4):
    """Run both pendulums side by side; return (max state error, speed-clip hits,
    torque-clip hits, max reward error, min reward, steps)."""
    ours = Pendulum(**params, torques=_ENV_WIDE_TORQUES, version=version)
    theirs = _env_gym_pendulum(gym, params["length"], params["mass"], version,
                               params.get("gravity", 10.0))
    rng = np.random.default_rng(12345)
    big = (_ENV_WIDE_TORQUES.index(-3.0), _ENV_WIDE_TORQUES.index(3.0))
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
                action = int(rng.integers(len(_ENV_WIDE_TORQUES)))
            torque_hits += abs(_ENV_WIDE_TORQUES[action]) > 2.0
            obs, reward, terminated, truncated, _ = ours.step(action)
            their_obs, their_reward, their_term, their_trunc, _ = theirs.step(
                np.array([_ENV_WIDE_TORQUES[action]]))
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


def _env_cartpole_policy(state, rng, episode):
    if episode % 2:   # simple linear controller: long episodes, some reach truncation
        x, x_dot, theta, theta_dot = state
        return int(theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0)
    return int(rng.integers(2))


# ----------------------------------------------------------------------------------------
# Agreement with Gymnasium
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("params", _ENV_PENDULUM_PARAMS, ids=_env_ids(_ENV_PENDULUM_PARAMS))
def test_pendulum_v1_matches_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    worst, speed_hits, torque_hits, worst_r, min_r, steps = _env_compare_pendulum_episodes(
        gym, params, "v1")
    assert steps == 4 * 200
    assert worst < _ENV_TOL
    assert worst_r < _ENV_TOL
    assert speed_hits > 0 and torque_hits > 0
    assert min_r >= -16.2736044


@pytest.mark.parametrize("params", _ENV_PENDULUM_PARAMS, ids=_env_ids(_ENV_PENDULUM_PARAMS))
def test_pendulum_v0_matches_old_gym_step_order(params):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    worst, speed_hits, torque_hits, worst_r, _, steps = _env_compare_pendulum_episodes(
        gym, params, "v0")
    assert steps == 4 * 200
    assert worst < _ENV_TOL
    assert worst_r < _ENV_TOL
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


@pytest.mark.parametrize("params", _ENV_CARTPOLE_PARAMS, ids=_env_ids(_ENV_CARTPOLE_PARAMS))
def test_cartpole_matches_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours = CartPole(**params)
    theirs = _env_gym_cartpole(gym, params["length"], params["masscart"],
                               params.get("masspole", 0.1), params.get("gravity", 9.8))
    rng = np.random.default_rng(54321)
    worst = 0.0
    steps = episode = terminations = 0
    while steps < 1200:   # many episodes: reset both and continue until enough steps
        ours.reset(seed=episode)
        theirs.reset(seed=episode)
        np.testing.assert_array_equal(ours.state, theirs.unwrapped.state)
        done = False
        while not done:
            action = _env_cartpole_policy(ours.state, rng, episode)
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
    assert worst < _ENV_TOL
    assert terminations > 0


def test_cartpole_agent_reaches_truncation_in_comparison_with_gymnasium():
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours = CartPole()
    theirs = _env_gym_cartpole(gym, 0.5, 1.0)
    ours.reset(seed=1)
    theirs.reset(seed=1)
    rng = np.random.default_rng(0)
    flags = []
    for _ in range(200):
        action = _env_cartpole_policy(ours.state, rng, episode=1)
        flags.append((ours.step(action)[2:4], theirs.step(action)[2:4]))
    assert flags[-1] == ((False, True), (False, True))
    assert all(a == b for a, b in flags)


def test_gymnasium_cartpole_ignores_masscart_assigned_after_construction():
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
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
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    for ours, theirs in ((Pendulum(), PendulumEnv()), (CartPole(), CartPoleEnv())):
        ours.reset(seed=seed)
        theirs.reset(seed=seed)
        np.testing.assert_array_equal(ours.state, theirs.state)
        ours.reset()   # unseeded resets continue the same Generator in both
        theirs.reset()
        np.testing.assert_array_equal(ours.state, theirs.state)


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_observation_space_bounds_equal_gymnasium(name):
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    ours = make(name).observation_space
    theirs = (PendulumEnv() if name == "Pendulum" else CartPoleEnv()).observation_space
    assert ours.shape == theirs.shape and ours.dtype == np.float64
    # Gymnasium stores float32 bounds: compare ours rounded to float32, exactly
    assert np.array_equal(ours.high.astype(np.float32), theirs.high)
    assert np.array_equal(ours.low.astype(np.float32), theirs.low)


def test_discrete_samples_equal_gymnasium_discrete_for_the_same_seed():
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours, theirs = envs.Discrete(5), gym.spaces.Discrete(5)
    ours.seed(42)
    theirs.seed(42)
    assert [ours.sample() for _ in range(100)] == [int(theirs.sample()) for _ in range(100)]
    assert CartPole().action_space.n == gym.make("CartPole-v1").action_space.n == 2


# ----------------------------------------------------------------------------------------
# A real gymnasium.Env: gymnasium.make, check_env, wrappers, trajectories
# ----------------------------------------------------------------------------------------
_ENV_IDS = ["smmotil/CartPole-v1", "smmotil/Pendulum-v0", "smmotil/Pendulum-v1"]


def _env_gymnasium():
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    envs.register_gymnasium()   # this file imported envs before gymnasium
    return gym


@pytest.mark.parametrize("env_id, params", [
    (env_id, {key: values[0]})
    for env_id in _ENV_IDS
    for key, values in PAPER_EXPERTS[env_id[8:-3]]["experts"].items()])
def test_gymnasium_make_takes_every_table_1_parameter(env_id, params):
    gym = _env_gymnasium()
    env = gym.make(f"envs:{env_id}", **params)
    assert isinstance(env.unwrapped, gym.Env) and isinstance(env.unwrapped, envs._Env)
    key, value = next(iter(params.items()))
    assert getattr(env.unwrapped, key) == value
    assert "CartPole" in env_id or env.unwrapped.version == env_id[-2:]
    assert env.spec.max_episode_steps == (500 if "CartPole" in env_id else 200)


@pytest.mark.parametrize("env_id", _ENV_IDS)
def test_gymnasium_check_env_passes_with_only_the_infinite_bound_warnings(env_id):
    gym = _env_gymnasium()
    from gymnasium.utils.env_checker import check_env
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(env_id, length=1.2).unwrapped)
    # not counted: matplotlib's "non-interactive" (Agg) and gym.make's DeprecationWarning
    # that Pendulum-v0 is older than Pendulum-v1 (it is: the paper's integrator order)
    messages = [str(w.message) for w in caught if w.category is not DeprecationWarning
                and "non-interactive" not in str(w.message)]
    expected = 2 if "CartPole" in env_id else 0   # x_dot, theta_dot unbounded, as Gymnasium's
    assert len(messages) == expected and all("infinity" in m for m in messages)


def _env_play(env, seed, n_steps, to_action):
    """States after each of n_steps steps, with (reward, terminated, truncated); the action is
    random three steps in ten, else the linear CartPole controller (long episodes)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    out = []
    for t in range(n_steps):
        x, x_dot, theta, theta_dot = (tuple(env.unwrapped.state) + (0.0, 0.0))[:4]
        action = int(theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0)
        if rng.random() < 0.3:
            action = int(rng.integers(2))
        _, reward, terminated, truncated, _ = env.step(to_action(action))
        out.append((*env.unwrapped.state, float(reward), terminated, truncated))
        if terminated or truncated:
            env.reset()
    return out


@pytest.mark.parametrize("ours_id, theirs_id", [("smmotil/CartPole-v1", "CartPole-v1"),
                                                 ("smmotil/Pendulum-v1", "Pendulum-v1")])
def test_registered_env_equals_gymnasium_and_envs_make_bit_for_bit(ours_id, theirs_id):
    gym = _env_gymnasium()
    pendulum = "Pendulum" in ours_id
    steps = 600 if pendulum else 1500
    ours = _env_play(gym.make(ours_id, **({"torques": (-1.0, 1.0)} if pendulum else {})),
                     3, steps, lambda a: a)
    torque = (lambda a: np.array([2.0 * a - 1.0])) if pendulum else (lambda a: a)
    theirs = _env_play(gym.make(theirs_id), 3, steps, torque)
    plain = _env_play(make("Pendulum" if pendulum else "CartPole",
                           **({"torques": (-1.0, 1.0)} if pendulum else {"max_steps": 500})),
                      3, steps, lambda a: a)
    assert ours == theirs == plain
    assert any(row[-1] for row in ours)        # truncation reached (TimeLimit's)
    assert pendulum or any(row[-2] for row in ours)


def test_registered_pendulum_v0_equals_envs_make_v0():
    gym = _env_gymnasium()
    env = gym.make("smmotil/Pendulum-v0", length=0.3)
    assert _env_play(env, 5, 300, lambda a: 4 * a) == _env_play(
        make("Pendulum", length=0.3, version="v0"), 5, 300, lambda a: 4 * a)


def test_gymnasium_wrappers_record_return_truncate_and_collect_frames():
    gym = _env_gymnasium()
    env = gym.wrappers.RecordEpisodeStatistics(gym.wrappers.TimeLimit(
        gym.make("smmotil/Pendulum-v1", render_mode="rgb_array"), max_episode_steps=7))
    env = gym.wrappers.RenderCollection(env)
    env.reset(seed=0)
    rewards, truncated = [], False
    while not truncated:
        _, reward, _, truncated, info = env.step(4)
        rewards.append(reward)
    assert info["episode"]["l"] == 7 and info["episode"]["r"] == pytest.approx(sum(rewards))
    frames = env.render()
    assert len(frames) == 8 and frames[0].shape == (500, 500, 3) and frames[0].dtype == np.uint8


def test_register_gymnasium_twice_keeps_one_registration():
    gym = _env_gymnasium()
    entry = gym.spec("smmotil/CartPole-v1").entry_point
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        envs.register_gymnasium()
    assert gym.spec("smmotil/CartPole-v1").entry_point is entry


def test_register_gymnasium_registers_the_ids_with_gymnasiums_limits_and_spaces():
    gym = _env_gymnasium()
    for env_id in _ENV_IDS:
        del gym.registry[env_id]      # registered again below, from scratch
    envs.register_gymnasium()
    specs = [gym.spec(env_id) for env_id in _ENV_IDS]
    assert [spec.max_episode_steps for spec in specs] == [500, 200, 200]
    assert [spec.reward_threshold for spec in specs] == [475.0, None, None]
    assert [spec.kwargs for spec in specs] == [
        {"max_steps": None}, {"version": "v0", "max_steps": None},
        {"version": "v1", "max_steps": None}]
    for env_id, cls in zip(_ENV_IDS, (CartPole, Pendulum, Pendulum)):
        env = gym.make(env_id).unwrapped
        assert (type(env).__name__, type(env).__doc__) == (cls.__name__, cls.__doc__)
        ours = cls()
        assert env.action_space == gym.spaces.Discrete(ours.n_actions)
        assert env.observation_space == gym.spaces.Box(
            ours.observation_space.low, ours.observation_space.high, dtype=np.float64)


def test_import_envs_never_imports_gymnasium():
    code = "import envs, sys; assert 'gymnasium' not in sys.modules; print(envs.make('CartPole'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=envs.__file__.rsplit("/", 1)[0] or ".", check=True)
    assert out.stdout.startswith("CartPole(length=0.5")


def test_gymnasium_make_module_form_imports_and_registers_envs():
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    code = ("import gymnasium; env = gymnasium.make('envs:smmotil/CartPole-v1', length=1.2); "
            "print(env.unwrapped.length, env.unwrapped.max_steps)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=envs.__file__.rsplit("/", 1)[0] or ".", check=True)
    assert out.stdout.split() == ["1.2", "None"]


# ----------------------------------------------------------------------------------------
# Reset options, as Gymnasium's classic-control envs take them
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, options", [
    ("CartPole", {"low": -0.2, "high": 0.1}), ("CartPole", {"high": 0.0}),
    ("Pendulum", {"x_init": 0.1, "y_init": 0.0}), ("Pendulum", {"y_init": 3.0}), (
        "Pendulum", {})])
def test_reset_options_give_gymnasium_start_states(name, options):
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    ours, theirs = make(name), (PendulumEnv if name == "Pendulum" else CartPoleEnv)()
    for seed in (0, 9):
        ours.reset(seed=seed, options=options)
        theirs.reset(seed=seed, options=options)
        np.testing.assert_array_equal(ours.state, theirs.state)


def test_reset_options_move_the_start_box():
    env = CartPole()
    starts = np.array([env.reset(seed=s, options={"low": 0.1, "high": 0.3})[0]
                       for s in range(50)])
    assert starts.min() >= 0.1 and starts.max() <= 0.3 and starts.max() > 0.25
    pend = Pendulum()
    pend.reset(seed=0, options={"x_init": 0.0, "y_init": 0.0})
    assert pend.state == (0.0, 0.0)
    assert abs(Pendulum().reset(seed=0, options=None)[0][2]) <= 1.0


def test_smallest_legal_values_are_accepted():
    assert CartPole().reset(seed=0, options={"low": 0.1, "high": 0.1})[0].tolist() == [0.1] * 4
    assert envs.Discrete(1).sample() == 0 and CartPole(gravity=0.5).gravity == 0.5
    assert Pendulum(gravity=0.5, mass=0.5, length=0.5).gravity == 0.5


def test_refused_reset_changes_nothing():
    env = CartPole()
    env.reset(seed=0)
    state, rng = env.state, env.np_random
    with pytest.raises(ValueError):
        env.reset(seed=1, options={"low": 1.0, "high": 0.0})
    assert env.state == state and env.np_random is rng


# ----------------------------------------------------------------------------------------
# Rendering: one drawing for render() and the animations
# ----------------------------------------------------------------------------------------

def _env_frame(name, state, **params):
    env = make(name, render_mode="rgb_array", **params)
    env.state = state
    return env.render()


def _env_blue_pixels(frame):
    """Number of the pole's C0-blue pixels."""
    return np.sum((frame[:, :, 2] > 150) & (frame[:, :, 0] < 100))


def _env_blue_columns(frame):
    """Mean column of the pole's C0-blue pixels, as a fraction of the frame width."""
    blue = (frame[:, :, 2] > 150) & (frame[:, :, 0] < 100)
    return np.nonzero(blue)[1].mean() / frame.shape[1]


def test_render_rgb_array_gives_uint8_frames_of_frame_size():
    for name, state in (("Pendulum", (0.0, 0.0)), ("CartPole", (0.0,) * 4)):
        frame = _env_frame(name, state)
        assert frame.dtype == np.uint8 and frame.shape == make(name).frame_size[::-1] + (3,)
    assert Pendulum.frame_size == (500, 500) and CartPole.frame_size == (600, 400)


def test_render_draws_the_state_in_gymnasium_conventions():
    # θ counter-clockwise: θ = +π/2 puts the rod tip on the left, θ = -π/2 on the right
    assert _env_blue_columns(_env_frame("Pendulum", (math.pi / 2, 0.0))) < 0.4
    assert _env_blue_columns(_env_frame("Pendulum", (-math.pi / 2, 0.0))) > 0.6
    # CartPole: the pole leans towards +x for θ > 0 and rides on the cart at x
    assert _env_blue_columns(_env_frame("CartPole", (0.0, 0.0, 0.2, 0.0))) > 0.5
    assert _env_blue_columns(_env_frame("CartPole", (-2.0, 0.0, 0.0, 0.0))) < 0.2
    upright = _env_frame("Pendulum", (0.0, 0.0))
    rows = np.nonzero((upright[:, :, 2] > 150) & (upright[:, :, 0] < 100))[0]
    assert rows.max() < 260        # the upright rod is above the pivot at the centre (250)
    long_pole = _env_frame("CartPole", (0.0,) * 4, length=1.2)
    short = _env_frame("CartPole", (0.0,) * 4, length=0.3)
    assert _env_blue_pixels(long_pole) > 2 * _env_blue_pixels(short)


def test_render_places_the_cart_at_x_and_the_rod_tip_at_length():
    # CartPole: the view spans ±1.2 x 2.4 m across the 600-pixel width; the cart is black
    frame = _env_frame("CartPole", (1.0, 0.0, 0.0, 0.0))
    black = np.nonzero(np.all(frame < 50, axis=2))[1] / frame.shape[1]
    assert abs(black.mean() - (1.0 + 2.88) / 5.76) < 0.01
    assert abs((black.max() - black.min()) - 0.4 / 5.76) < 0.01     # the cart is 0.4 m wide
    # Pendulum: the view spans ±1.2 l; the rod tip (θ = π/2, left) is l from the pivot
    rod = np.nonzero((lambda f: (f[:, :, 2] > 150) & (f[:, :, 0] < 100))(
        _env_frame("Pendulum", (math.pi / 2, 0.0), length=0.5)))[1] / 500
    assert abs(rod.min() - (0.5 - 1 / 2.4)) < 0.02 and abs(rod.max() - 0.5) < 0.02


def test_render_follows_steps_and_close_can_be_repeated():
    env = CartPole(render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for t in range(10):
        env.step(t % 2)
    assert not np.array_equal(first, env.render())
    env.close()
    env.close()
    assert env.render().shape == (400, 600, 3)   # a closed env draws again on demand


def test_render_human_shows_a_pyplot_window_and_close_closes_it():
    plt = pytest.importorskip("matplotlib.pyplot")
    env = Pendulum(render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)     # Agg: "non-interactive"
        env.reset(seed=0)                              # reset draws, as Gymnasium's
        assert env._figure is not None
        env.state = (0.0, 0.0)
        env.close()
        assert env.step(0)[3] is False and env._figure is not None   # and so does step
        assert env.render() is None
    number = env._figure.number
    assert plt.fignum_exists(number)
    other = plt.figure()                       # the current figure is not the env's
    env.close()
    assert not plt.fignum_exists(number) and plt.fignum_exists(other.number)
    Pendulum(render_mode="human").close()      # nothing rendered: other figures stay open
    Pendulum(render_mode="rgb_array").close()
    assert plt.fignum_exists(other.number)
    plt.close(other)


# Frame geometry. render() draws at 100 dpi on axes that fill the frame with equal scales
# (matplotlib's aspect "equal" shrinks the box about its centre); the tests measure what a
# frame shows in metres and points, with the view and sizes the docstrings give.
_C0, _GRAY_3, _GRAY_6 = (31, 119, 180), (77, 77, 77), (153, 153, 153)  # "C0", "0.3", "0.6"
_PX_PER_PT = 100 / 72


def _coverage(frame, *colours):
    """Per pixel, the fraction of each colour painted over the white background (least
    squares on the three channels): shape (len(colours), H, W)."""
    paint = np.array(colours, dtype=float).T - 255.0                        # (3, k)
    seen = frame.reshape(-1, 3).T.astype(float) - 255.0                      # (3, H W)
    return np.linalg.lstsq(paint, seen, rcond=None)[0].reshape((len(colours),) + frame.shape[:2])


def _scene(frame, xlim, ylim):
    """Pixel centres in scene metres (x right, y up), and the pixels per metre."""
    h, w = frame.shape[:2]
    scale = min(w / (xlim[1] - xlim[0]), h / (ylim[1] - ylim[0]))
    col, row = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    return sum(xlim) / 2 + (col - w / 2) / scale, sum(ylim) / 2 - (row - h / 2) / scale, scale


def _along(x, y, base, tip, scale):
    """Each pixel's position along the segment base -> tip and its distance from the
    segment's line, and the segment's length, all in pixels."""
    length = math.dist(base, tip)
    ux, uy = (tip[0] - base[0]) / length, (tip[1] - base[1]) / length
    s = ((x - base[0]) * ux + (y - base[1]) * uy) * scale
    t = np.abs(-(x - base[0]) * uy + (y - base[1]) * ux) * scale
    return s, t, length * scale


def _check_stroke(ink, s, t, length):
    """A 4-point line along s in [0, length] with round ends: its width away from the ends,
    and the ink of its last 15 pixels with the half-disc cap beyond the tip."""
    width, near = 4 * _PX_PER_PT, t < 10
    middle = near & (s > length / 2) & (s < 3 * length / 4)
    assert abs(ink[middle].sum() / (length / 4) - width) < 0.1
    round_end = 15 * width + math.pi * width**2 / 8        # a square end adds 3.3 more
    assert abs(ink[near & (s > length - 15)].sum() - round_end) < 1.5


@pytest.mark.parametrize("length, theta", [(0.7, 0.3), (0.4, -2.0)])
def test_render_draws_the_rod_to_scale_with_a_gray_pivot(length, theta):
    frame = _env_frame("Pendulum", (theta, 0.0), length=length)
    rod, pivot = _coverage(frame, _C0, _GRAY_3)
    x, y, scale = _scene(frame, (-1.2 * length, 1.2 * length), (-1.2 * length, 1.2 * length))
    tip = (-length * math.sin(theta), length * math.cos(theta))         # θ counter-clockwise
    _check_stroke(rod, *_along(x, y, (0.0, 0.0), tip, scale))
    # the pivot: a 4-point disc with matplotlib's 1-point edge, centred on (0, 0)
    at = np.hypot(x, y) * scale < 10
    assert abs(pivot[at].sum() - math.pi * (5 * _PX_PER_PT / 2)**2) < 3
    assert np.hypot((pivot * x)[at].sum(), (pivot * y)[at].sum()) / pivot[at].sum() * scale < 1


@pytest.mark.parametrize("length, x_cart, theta", [(0.3, 1.0, 0.2), (2.0, -0.5, -0.1)])
def test_render_draws_cart_track_and_pole_to_scale(length, x_cart, theta):
    frame = _env_frame("CartPole", (x_cart, 0.0, theta, 0.0), length=length)
    x, y, scale = _scene(frame, (-2.88, 2.88), (-0.3, 2.2 * length))  # x: ±1.2 x_threshold
    cart = np.all(frame < 60, axis=2)                                    # black
    edges = [x[cart].min(), x[cart].max(), y[cart].min(), y[cart].max()]
    np.testing.assert_allclose(edges, [x_cart - 0.2, x_cart + 0.2, -0.12, 0.12],
                               atol=1.5 / scale)                        # 0.4 m x 0.24 m
    # the track: a 0.8-point line at y = 0 across the view, seen beside the cart
    (track,) = _coverage(frame, _GRAY_6)
    beside = (np.abs(x[0] - x_cart) > 1.0) & (np.abs(x[0]) < 2.8)
    assert abs(track[:, beside].sum() / beside.sum() - 0.8 * _PX_PER_PT) < 0.1
    assert abs((track * y)[:, beside].sum() / track[:, beside].sum()) * scale < 1
    # the pole: 2 l from the cart's centre, leaning towards +x for θ > 0
    tip = (x_cart + 2 * length * math.sin(theta), 2 * length * math.cos(theta))
    _check_stroke(_coverage(frame, _C0)[0], *_along(x, y, (x_cart, 0.0), tip, scale))


def test_render_keeps_its_sizes_under_other_matplotlib_defaults():
    import matplotlib
    others = {"figure.dpi": 40, "figure.figsize": (2.0, 3.0), "lines.linewidth": 9.0,
              "lines.linestyle": ":", "lines.markersize": 20.0, "lines.solid_capstyle": "butt"}
    for name, state in (("Pendulum", (0.4, 0.0)), ("CartPole", (0.5, 0.0, 0.1, 0.0))):
        plain = _env_frame(name, state)
        with matplotlib.rc_context(others):
            np.testing.assert_array_equal(_env_frame(name, state), plain)


@pytest.mark.parametrize("name, fps", [("Pendulum", 20), ("CartPole", 50)])
def test_render_human_window_is_frame_size_and_shows_each_frame_for_1_over_fps(name, fps,
                                                                               monkeypatch):
    import matplotlib
    import matplotlib.pyplot as plt
    pauses = []
    monkeypatch.setattr(plt, "pause", pauses.append)
    env = make(name, render_mode="human")
    with matplotlib.rc_context({"figure.dpi": 40, "figure.figsize": (2.0, 3.0)}):
        env.reset(seed=0)
    env.step(0)
    try:
        assert env._figure.dpi == 100
        assert tuple(env._figure.get_size_inches() * 100) == pytest.approx(env.frame_size)
        assert pauses == [1 / fps, 1 / fps]                    # one per reset and per step
    finally:
        env.close()


def test_metadata_spec_and_unwrapped_are_gymnasiums():
    for env, fps in ((Pendulum(), 20), (CartPole(), 50)):
        assert env.metadata == {"render_modes": ["human", "rgb_array"], "render_fps": fps}
        assert env.spec is None and env.unwrapped is env and env.render_mode is None


# ----------------------------------------------------------------------------------------
# Spaces
# ----------------------------------------------------------------------------------------

def test_box_samples_equal_gymnasium_box_for_the_same_seed():
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    # 2, 2, 3 and 4 coordinates bounded, unbounded, bounded below only, above only
    inf = math.inf
    low = [-1.0, 2.0, -inf, -inf, 0.5, 0.0, -3.0, -inf, -inf, -inf, -inf]
    high = [1.0, 3.0, inf, inf, inf, inf, inf, 2.0, 0.0, -1.0, 5.0]
    ours, theirs = envs.Box(low, high), gym.spaces.Box(np.array(low), np.array(high),
                                                       dtype=np.float64)
    assert ours.seed(3) == theirs.seed(3) == 3
    for _ in range(20):
        np.testing.assert_array_equal(ours.sample(), theirs.sample())
    samples = np.array([ours.sample() for _ in range(500)])
    assert all(ours.contains(x) for x in samples) and samples[:, 0].min() < -0.9


@pytest.mark.parametrize("x", [0, 1, True, np.int64(1), np.array(1), np.uint8(0), 2, -1, 1.0,
                               np.bool_(True), "1", None, np.array([1]), np.float64(1.0)])
def test_discrete_contains_equals_gymnasium_contains(x):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    assert envs.Discrete(2).contains(x) == gym.spaces.Discrete(2).contains(x)
    assert envs.Discrete(3, start=-1).contains(x) == gym.spaces.Discrete(3, start=-1).contains(x)


@pytest.mark.parametrize("x", [[0.0, 0.5], np.zeros(2), np.zeros(2, np.float32), [0, 0],
                               [2.0, 0.0], [0.0], np.zeros(3), "ab", [None, 0.0], ["0.5", "1"],
                               np.zeros(2, complex)])
def test_box_contains_equals_gymnasium_contains(x):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours = envs.Box([-1.0, 0.0], [1.0, 1.0])
    theirs = gym.spaces.Box(np.array([-1.0, 0.0]), np.array([1.0, 1.0]), dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # Gymnasium warns when it casts a list
        assert ours.contains(x) == theirs.contains(x)


def test_spaces_attributes_equality_and_repr():
    space = envs.Discrete(3, start=-1)
    assert (space.n, space.start, space.shape, space.dtype) == (3, -1, (), np.int64)
    assert repr(space) == "Discrete(3, start=-1)" and repr(envs.Discrete(2)) == "Discrete(2)"
    assert space == envs.Discrete(3, start=-1) != envs.Discrete(3) != envs.Discrete(4)
    space.seed(0)
    assert sorted({space.sample() for _ in range(100)}) == [-1, 0, 1]
    box = CartPole().observation_space
    assert repr(box).startswith("Box([-4.8 ") and repr(box).endswith("inf], (4,), float64)")
    assert box == CartPole().observation_space != Pendulum().observation_space
    assert box != envs.Box(box.low, box.high * 2) and box != box.low.tolist()
    assert box != envs.Box(np.append(box.low, 0.0), np.append(box.high, 0.0))
    assert envs.Box([0.0], [1.0]) != envs.Box([-1.0], [1.0])
    assert envs.Discrete(2) != 2


def test_space_seed_returns_the_seed_and_none_draws_one():
    space = envs.Discrete(3)
    drawn = space.seed()
    assert isinstance(drawn, int) and drawn > 2**32
    first = [space.sample() for _ in range(20)]
    space.seed(drawn)
    assert [space.sample() for _ in range(20)] == first
    assert space.seed(0) == 0
    assert space.sample() in range(3)


@pytest.mark.parametrize("name, n", [("Pendulum", 5), ("CartPole", 2)])
def test_action_space_samples_are_valid_and_reproducible_from_a_seed(name, n):
    env = make(name)
    env.action_space.seed(7)
    first = [env.action_space.sample() for _ in range(300)]
    env.action_space.seed(7)
    again = [env.action_space.sample() for _ in range(300)]
    env.action_space.seed(8)
    other = [env.action_space.sample() for _ in range(300)]
    assert first == again and first != other
    assert sorted(set(first)) == list(range(n)) and all(type(a) is int for a in first)
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[1] <= 1.0


def test_action_space_contains_exactly_the_actions_step_accepts():
    env = Pendulum()
    for action in (0, 4, np.int64(2), np.array(3), True, -1, 5, 1.0, np.bool_(True), "1", None):
        env.state = (0.0, 0.0)
        try:
            env.step(action)
            accepted = True
        except (TypeError, ValueError):
            accepted = False
        assert accepted == env.action_space.contains(action), action


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_observations_stay_in_observation_space(name):
    env = make(name)
    obs, _ = env.reset(seed=0)
    inside = [env.observation_space.contains(obs)]
    for t in range(400):   # Pendulum: bang-bang pumps |θ̇| to the ±8 clip
        action = (4 if obs[2] >= 0 else 0) if name == "Pendulum" else t % 2
        obs, _, terminated, truncated, _ = env.step(action)
        inside.append(env.observation_space.contains(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    assert all(inside) and len(inside) == 401
    high = env.observation_space.high
    assert not env.observation_space.contains(np.where(np.isfinite(high), high * 1.001, 0.0))
    assert not env.observation_space.contains(-np.where(np.isfinite(high), high * 1.001, 0.0))
    assert not env.observation_space.contains(np.zeros(len(high) + 1))


def test_box_bounds_are_float64_and_closed():
    box = envs.Box([0, -1], [1, 2])   # integer bounds become float64
    assert (box.low.dtype, box.high.dtype, box.dtype, box.shape) == (np.float64,) * 3 + ((2,),)
    assert box.contains(box.low) and box.contains(box.high) and box.contains([0.5, 0.0])
    assert not box.contains([0.5, 2.5]) and not box.contains([-0.1, 0.0])


def test_pendulum_observation_reaches_the_speed_bound_exactly():
    env = Pendulum(length=0.3)
    env.state = (math.pi, 0.0)
    speeds = [env.step(4)[0][2] for _ in range(40)]
    assert max(speeds) == env.observation_space.high[2] == 8.0


def test_n_actions_and_obs_dim_follow_the_spaces():
    for env, n, dim in ((Pendulum(), 5, 3), (Pendulum(torques=_ENV_WIDE_TORQUES), 7, 3),
                        (CartPole(), 2, 4)):
        assert (env.n_actions, env.action_space.n, env.obs_dim) == (n, n, dim)
        assert env.observation_space.shape == (dim,) and env.observation_space.dtype == float
        assert type(env.n_actions) is int
# Determinism, the masscart = 0.001 expert, shapes, truncation
# ----------------------------------------------------------------------------------------

def _env_rollout(env, seed, n_steps):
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
    a = _env_rollout(make(name), 3, 500)
    b = _env_rollout(make(name), 3, 500)
    c = _env_rollout(make(name), 4, 500)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or np.max(np.abs(a - c)) > 0.0


def test_env_generator_is_made_on_first_use_and_kept_by_unseeded_resets():
    env = CartPole()
    rng = env.np_random
    assert isinstance(rng, np.random.Generator) and env.np_random is rng
    env.reset()
    assert env.np_random is rng
    env.reset(seed=1)
    assert env.np_random is not rng
    # the seeded reset drew the 4 start components; the Generator continues after them
    assert np.array_equal(env.np_random.random(3), np.random.default_rng(1).random(7)[4:])
    env.np_random = np.random.default_rng(5)       # Gymnasium lets a Generator be assigned
    env.reset()
    assert env.state == tuple(np.random.default_rng(5).uniform(-0.05, 0.05, 4).tolist())


def _env_longest_episode(env, state, depth):
    """Most steps any action sequence of length <= depth lasts from ``state``
    (the terminating step counted); exhaustive search."""
    if depth == 0:
        return 0
    best = 0
    for action in range(env.n_actions):
        env.state = state
        _, _, terminated, _, _ = env.step(action)
        best = max(best, 1 if terminated else 1 + _env_longest_episode(env, env.state,
                                                                       depth - 1))
    return best


def test_cartpole_masscart_0001_no_sequence_survives_past_step_2():
    zero = (0.0, 0.0, 0.0, 0.0)
    assert _env_longest_episode(CartPole(length=0.5, masscart=0.001), zero, depth=8) == 2
    # the agent's cart survives the whole search depth from the same state
    assert _env_longest_episode(CartPole(length=0.5, masscart=1.0), zero, depth=8) == 8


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


def test_cartpole_termination_is_strict_at_both_thresholds():
    env = CartPole()
    x_max, theta_max = env.x_threshold, env.theta_threshold_radians
    assert (x_max, theta_max) == (2.4, 12 * 2 * math.pi / 360)
    flags = []
    for start in [(x_max, 0.0, 0.0, 0.0), (-x_max, 0.0, 0.0, 0.0), (0.0, 0.0, theta_max, 0.0),
                  (0.0, 0.0, -theta_max, 0.0), (x_max + 1e-12, 0.0, 0.0, 0.0),
                  (0.0, 0.0, -theta_max - 1e-12, 0.0)]:
        env.state = start   # zero velocities: the step leaves x and θ exactly in place
        flags.append(env.step(0)[2])
    assert flags == [False, False, False, False, True, True]


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_one_step_episode_is_allowed(name):
    env = make(name, max_steps=1)
    env.state = (0.0,) * len(env.STATE_NAMES)
    assert env.step(0)[3] is True and env.max_steps == 1


def test_defaults_are_the_agents_and_gymnasiums_parameters():
    assert repr(Pendulum()) == ("Pendulum(length=1.0, mass=1.0, gravity=10.0, torques=(-2.0, "
                                "-1.0, 0.0, 1.0, 2.0), max_steps=200, version='v1')")
    assert repr(CartPole()) == ("CartPole(length=0.5, masscart=1.0, masspole=0.1, "
                                "gravity=9.8, max_steps=200)")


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
        assert env.elapsed_steps == 0 and env.state is None


def test_numpy_integer_actions_equal_int_actions():
    a, b = Pendulum(), Pendulum()
    a.state = b.state = (1.0, 0.5)
    obs_a, r_a = a.step(np.int64(3))[:2]
    obs_b, r_b = b.step(3)[:2]
    assert np.array_equal(obs_a, obs_b) and r_a == r_b


def test_rejected_action_does_not_advance_the_episode():
    env = CartPole()
    env.reset(seed=0)
    before = env.state
    for action in (2, 1.0, np.bool_(True)):
        with pytest.raises((TypeError, ValueError)):
            env.step(action)
    assert env.elapsed_steps == 0 and env.state == before


def test_state_assignment_accepts_arrays_as_plain_floats():
    env = CartPole()
    env.state = np.array([0.0, 1.0, 0.0, 0.0])
    assert env.state == (0.0, 1.0, 0.0, 0.0) and type(env.state[1]) is float


def test_derived_quantities_follow_parameters():
    env = CartPole(length=1.2, masscart=5.0, masspole=0.2)
    assert abs(env.total_mass - 5.2) < 1e-15 and abs(env.polemass_length - 0.24) < 1e-15
    pend = Pendulum(length=0.5, mass=2.0, gravity=10.0)
    assert abs(pend.torque_coefficient - 6.0) < 1e-15
    assert abs(pend.gravity_coefficient - 30.0) < 1e-15


def test_repr_lists_every_constructor_parameter():
    assert repr(Pendulum(length=0.5, max_steps=7, version="v0")) == (
        "Pendulum(length=0.5, mass=1.0, gravity=10.0, torques=(-2.0, -1.0, 0.0, 1.0, 2.0), "
        "max_steps=7, version='v0')")


def test_paper_experts_table_is_table_1():
    assert PAPER_EXPERTS == {
        "Pendulum": {"agent": {"length": 1.0, "mass": 1.0},
                     "experts": {"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                                 "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}},
        "CartPole": {"agent": {"length": 0.5, "masscart": 1.0},
                     "experts": {"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                                 "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}},
    }
    assert expert_params("CartPole", "masscart")[0] == {"length": 0.5, "masscart": 0.001}
    assert len(_ENV_PENDULUM_PARAMS) == 12 and len(_ENV_CARTPOLE_PARAMS) == 13
    expert_params("Pendulum", "mass")[0]["length"] = 2.0   # a fresh dict: the table stays
    assert PAPER_EXPERTS["Pendulum"]["agent"]["length"] == 1.0


# ----------------------------------------------------------------------------------------
# Bad input: one row per check, (call, exception, the argument the message names)
# ----------------------------------------------------------------------------------------

def _env_call(f, *args, **kwargs):
    """``f(*args, **kwargs)`` deferred to the test (a row of the bad-input table)."""
    return lambda: f(*args, **kwargs)


def _env_started(name):
    env = make(name)
    env.reset(seed=0)
    return env


_ENV_PHYSICAL = [("Pendulum", "length"), ("Pendulum", "mass"), ("Pendulum", "gravity"),
                 ("CartPole", "length"), ("CartPole", "masscart"), ("CartPole", "masspole"),
                 ("CartPole", "gravity")]
_ENV_BAD = (
    # a physical parameter is a finite number > 0: zero, inf (nan alike) and a non-number
    [pytest.param(_env_call(make, name, **{arg: value}), error, arg, id=f"{name}-{arg}={value}")
     for name, arg in _ENV_PHYSICAL
     for value, error in [(0.0, ValueError), (float("inf"), ValueError), (True, TypeError)]]
    + [pytest.param(_env_call(Pendulum, length=-1.0), ValueError, "length", id="length<0"),
       pytest.param(_env_call(Pendulum, mass=float("nan")), ValueError, "mass", id="mass=nan"),
       pytest.param(_env_call(CartPole, gravity="9.8"), TypeError, "gravity", id="gravity=str")]
    # the integer check: not an integer (bool, float), below the minimum
    + [pytest.param(_env_call(cls, max_steps=value), error, "max_steps",
                    id=f"{cls.__name__}-max_steps={value!r}")
       for cls in (Pendulum, CartPole)
       for value, error in [(0, ValueError), (1.5, TypeError), (True, TypeError)]]
    + [pytest.param(_env_call(Pendulum, torques=value), error, regex, id=f"torques={value!r}")
       for value, error, regex in [((), ValueError, "torques"), ("abc", TypeError, "torques"),
                                   (2.0, TypeError, "torques"),
                                   ((1.0, "2"), TypeError, r"torques\[1\]"),
                                   ((0.0, float("nan")), ValueError, r"torques\[1\]")]]
    + [pytest.param(_env_call(Pendulum, version=value), ValueError, "version",
                    id=f"version={value!r}") for value in ["v2", 1]]
    + [pytest.param(_env_call(cls, render_mode=value), ValueError, "render_mode",
                    id=f"{cls.__name__}-render_mode={value!r}")
       for cls in (Pendulum, CartPole) for value in ["rgb", "rgb_array_list"]]
    + [pytest.param(_env_call(make, value), ValueError, "name", id=f"make-name={value!r}")
       for value in ["Acrobot", None]]
    + [pytest.param(_env_call(expert_params, *args), ValueError, arg, id=f"expert_params{args}")
       for args, arg in [(("Acrobot", "length"), "name"), (("Pendulum", "masscart"), "varied"),
                         (("CartPole", None), "varied")]]
    # actions: Gymnasium's Discrete.contains rule (a float, np.bool_, str, None, out of range)
    + [pytest.param(_env_call(_env_started(name).step, value), error, "action",
                    id=f"{name}-action={value!r}")
       for name in ("Pendulum", "CartPole")
       for value, error in [(1.0, TypeError), (np.bool_(False), TypeError), ("1", TypeError),
                            (np.array([1]), TypeError), (-1, ValueError), (5, ValueError)]]
    + [pytest.param(_env_call(setattr, Pendulum(), "state", value), error, regex,
                    id=f"state={value!r}")
       for value, error, regex in [((1.0,), ValueError, r"Pendulum\.state"),
                                   ((float("nan"), 0.0), ValueError, r"\btheta\b"),
                                   ((0.0, "a"), TypeError, r"\btheta_dot\b"),
                                   ("ab", TypeError, r"Pendulum\.state"),
                                   (3.0, TypeError, r"Pendulum\.state")]]
    + [pytest.param(_env_call(setattr, CartPole(), "state", (0.0,) * 3), ValueError,
                    r"CartPole\.state", id="cartpole-state")]
    + [pytest.param(_env_call(call, seed=value), error, "seed", id=f"{what}-seed={value!r}")
       for what, call in [("reset", CartPole().reset), ("space", envs.Discrete(2).seed)]
       for value, error in [(-1, ValueError), (1.5, TypeError), (True, TypeError)]]
    # reset options: Gymnasium's keys only, finite numbers, a box that is not empty
    + [pytest.param(_env_call(CartPole().reset, options=value), error, regex,
                    id=f"cartpole-options={value!r}")
       for value, error, regex in [([("low", 0.0)], TypeError, "options"),
                                   ({"x_init": 1.0}, ValueError, "options"),
                                   ({"low": "0"}, TypeError, r"options\['low'\]"),
                                   ({"high": float("nan")}, ValueError, r"options\['high'\]"),
                                   ({"low": 0.1, "high": 0.0}, ValueError, r"options\['low'\]")]]
    + [pytest.param(_env_call(Pendulum().reset, options=value), error, regex,
                    id=f"pendulum-options={value!r}")
       for value, error, regex in [({"low": 0.0}, ValueError, "options"),
                                   ({"x_init": -0.1}, ValueError, r"options\['x_init'\]"),
                                   ({"y_init": None}, TypeError, r"options\['y_init'\]")]]
    + [pytest.param(_env_call(envs.Discrete, value), error, r"\bn\b", id=f"Discrete({value!r})")
       for value, error in [(0, ValueError), (2.5, TypeError), (True, TypeError)]]
    + [pytest.param(_env_call(envs.Discrete, 2, start=0.5), TypeError, "start", id="start=0.5")]
    + [pytest.param(_env_call(envs.Box, *args), ValueError, "low", id=f"Box{args}")
       for args in [([0.0, 1.0], [1.0]), ([1.0], [0.0]), (0.0, 1.0)]]
    + [pytest.param(_env_call(setattr, CartPole(), "np_random", 3), TypeError, "np_random",
                    id="np_random=3")]
    + [pytest.param(_env_call(setattr, make(name), arg, 2.0), AttributeError, arg,
                    id=f"{name}.{arg}=2.0")
       for name, arg in [("Pendulum", "length"), ("Pendulum", "mass"), ("Pendulum", "torques"),
                         ("Pendulum", "gravity"), ("Pendulum", "version"),
                         ("Pendulum", "max_steps"), ("CartPole", "length"),
                         ("CartPole", "masscart"), ("CartPole", "masspole"),
                         ("CartPole", "gravity")]]
)


@pytest.mark.parametrize("call, error, regex", _ENV_BAD)
def test_envs_bad_input_raises_naming_the_argument(call, error, regex):
    with pytest.raises(error, match=rf"(?<!\w){regex}(?!\w)"):
        call()


_ENV_UNITS = {"length": "(m)", "mass": "(kg)", "masscart": "(kg)", "masspole": "(kg)",
              "gravity": "(m/s^2)"}


@pytest.mark.parametrize("name, arg", _ENV_PHYSICAL)
def test_a_physical_parameters_message_says_positive_in_its_unit(name, arg):
    for value, error in [(-1.0, ValueError), ("1", TypeError)]:
        with pytest.raises(error, match=rf"positive number {re.escape(_ENV_UNITS[arg])}"):
            make(name, **{arg: value})


# What a message says beyond the argument's name: the expectation's key word and what was
# given (its type for a TypeError), as the house rule for bad input asks.
_ENV_SAYS = [
    pytest.param(_env_call(Pendulum, mass="1"), TypeError, "of type str", id="type of a float"),
    pytest.param(_env_call(CartPole, max_steps=1.5), TypeError, "of type float", id="int type"),
    pytest.param(_env_call(setattr, Pendulum(), "state", 3.0), TypeError, "of type float",
                 id="sequence type"),
    pytest.param(_env_call(CartPole().reset, options=[1]), TypeError, "of type list",
                 id="options type"),
    pytest.param(_env_call(_env_started("CartPole").step, 0.5), TypeError, "of type float",
                 id="action type"),
    pytest.param(_env_call(_env_started("CartPole").step, 0.5), TypeError, r"range\(0, 2\)",
                 id="action type range"),
    pytest.param(_env_call(_env_started("CartPole").step, 2), ValueError, r"range\(0, 2\)",
                 id="action range"),
    pytest.param(_env_call(envs._checked_action, 0.5, 2, 1), TypeError, r"range\(1, 3\)",
                 id="type range with start"),
    pytest.param(_env_call(envs._checked_action, 0, 2, 1), ValueError, r"range\(1, 3\)",
                 id="range with start"),
    pytest.param(_env_call(Pendulum, torques=()), ValueError, "non-empty", id="torques empty"),
    pytest.param(_env_call(setattr, Pendulum(), "state", (0.0,)), ValueError, "length-2",
                 id="state length"),
    pytest.param(_env_call(setattr, Pendulum(), "state", (math.nan, 0.0)), ValueError,
                 "finite number", id="state finite"),
    pytest.param(_env_call(Pendulum().reset, options={"x_init": math.inf}), ValueError,
                 "finite number", id="options finite"),
]


@pytest.mark.parametrize("call, error, says", _ENV_SAYS)
def test_envs_messages_say_what_was_expected_and_given(call, error, says):
    with pytest.raises(error, match=says):
        call()


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_render_refuses_without_render_mode_or_before_reset(name):
    with pytest.raises(RuntimeError, match=r"\brender_mode\b"):
        _env_started(name).render()
    with pytest.raises(RuntimeError, match=r"\breset\b"):
        make(name, render_mode="rgb_array").render()


def test_refused_parameter_assignment_keeps_the_parameter():
    env = CartPole()
    with pytest.raises(AttributeError):
        env.length = 2.0
    assert env.length == 0.5 and env.polemass_length == 0.05
