"""Tests of envs.py: agreement with Gymnasium step by step, Gymnasium's checker, registry and
wrappers, spaces, seeding, episode ends, rendering and bad input. Copied beside envs.py, it runs
with numpy and pytest alone: what needs Gymnasium or matplotlib skips, saying why."""

import math
import pathlib
import re
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

import envs
from envs import CartPole, PAPER_EXPERTS, Pendulum, expert_params, make

try:
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
except ImportError:
    matplotlib = None
needs_matplotlib = pytest.mark.skipif(
    matplotlib is None, reason="matplotlib draws the frames of render() (pip install matplotlib)")
GYM_REASON = "gymnasium is the test-only oracle for the physics (pip install gymnasium)"
TOL = 1e-9
WIDE_TORQUES = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)   # beyond ±2: the actuator clip acts
REWARD_MIN = -(math.pi**2 + 0.1 * 8.0**2 + 0.001 * 2.0**2)    # -16.2736044, Pendulum's worst
IDS = ["smmotil/CartPole-v1", "smmotil/Pendulum-v0", "smmotil/Pendulum-v1"]


def all_params(name):
    """The agent, the ten Table 1 experts and the agent under another gravity (CartPole: and
    another pole mass), as constructor keywords: every parameter takes a non-default value."""
    agent = PAPER_EXPERTS[name]["agent"]
    other = {"gravity": 9.81} if name == "Pendulum" else {"gravity": 12.0, "masspole": 0.5}
    return ([dict(agent)] + [p for varied in PAPER_EXPERTS[name]["experts"]
                             for p in expert_params(name, varied)]
            + [{**agent, key: value} for key, value in other.items()])


PENDULUM_PARAMS, CARTPOLE_PARAMS = all_params("Pendulum"), all_params("CartPole")


def started(name, **params):
    env = make(name, **params)
    env.reset(seed=0)
    return env


def gymnasium():
    # envs, imported above, has imported gymnasium (if installed) and registered the ids
    return pytest.importorskip("gymnasium", reason=GYM_REASON)


# ---- Gymnasium 1.4's classic-control envs as oracles ----
def gym_pendulum(gym, version, length, mass, gravity=10.0):
    """Gymnasium's Pendulum-v1, or for "v0" gym <= 0.20's step order: the angle moves with the
    UNCLIPPED speed (old gym's -sin(θ + π) kept as sin θ: rounding θ + π moved rewards 3e-9)."""
    from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

    class OldGymPendulumV0(PendulumEnv):
        def step(self, u):
            th, thdot = self.state
            g, m, l, dt = self.g, self.m, self.l, self.dt
            u = np.clip(u, -self.max_torque, self.max_torque)[0]
            costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
            newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
            newth = th + newthdot * dt
            self.state = np.array([newth, np.clip(newthdot, -self.max_speed, self.max_speed)])
            return self._get_obs(), -costs, False, False, {}

    raw = (PendulumEnv if version == "v1" else OldGymPendulumV0)(g=gravity)
    raw.l, raw.m = length, mass    # read on every step: nothing derived to refresh
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def gym_cartpole(gym, length, masscart, masspole=0.1, gravity=9.8):
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    raw = CartPoleEnv()
    raw.length, raw.masscart, raw.masspole, raw.gravity = length, masscart, masspole, gravity
    # CartPoleEnv caches these in __init__; without this the assignments above are stale
    raw.total_mass, raw.polemass_length = masspole + masscart, masspole * length
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def side_by_side(ours, theirs, policy, their_action, min_steps):
    """Run both envs on the same actions (episode k seeded k) for ``min_steps`` steps or more,
    asserting they agree on each; return its (state, action, reward, terminated, truncated)."""
    rows, episode = [], 0
    while len(rows) < min_steps:
        ours.reset(seed=episode)
        theirs.reset(seed=episode)
        assert ours.state == tuple(theirs.unwrapped.state)
        done = False
        while not done:
            action = policy(ours.state, episode)
            obs, reward, terminated, truncated, _ = ours.step(action)
            their_obs, their_reward, *their_flags, _ = theirs.step(their_action(action))
            assert [terminated, truncated] == their_flags
            np.testing.assert_allclose(ours.state, theirs.unwrapped.state, rtol=0, atol=TOL)
            assert abs(reward - float(their_reward)) < TOL
            np.testing.assert_allclose(obs, their_obs, rtol=1e-6, atol=1e-6)  # theirs: float32
            rows.append((ours.state, action, reward, terminated, truncated))
            done = terminated or truncated
        episode += 1
    return rows


@pytest.mark.parametrize("version", ["v0", "v1"])
@pytest.mark.parametrize("params", PENDULUM_PARAMS, ids=str)
def test_pendulum_equals_gymnasium_step_by_step(params, version):
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    rng = np.random.default_rng(12345)

    def policy(state, episode):   # odd episodes bang-bang: pumps |θ̇| into the ±8 clip
        return (WIDE_TORQUES.index(3.0 if state[1] >= 0 else -3.0) if episode % 2
                else int(rng.integers(len(WIDE_TORQUES))))
    rows = side_by_side(Pendulum(**params, torques=WIDE_TORQUES, version=version),
                        gym_pendulum(gym, version, **params), policy,
                        lambda action: [WIDE_TORQUES[action]], 4 * 200)
    assert len(rows) == 4 * 200 and not any(row[3] for row in rows)
    assert all(REWARD_MIN <= row[2] <= 0.0 for row in rows)
    assert any(abs(state[1]) == 8.0 for state, *_ in rows)             # the speed clip acts
    assert any(abs(WIDE_TORQUES[row[1]]) > 2.0 for row in rows)       # the torque clip acts


@pytest.mark.parametrize("params", CARTPOLE_PARAMS, ids=str)
def test_cartpole_equals_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    rng = np.random.default_rng(54321)

    def policy(state, episode):   # odd episodes a linear controller: the agent's truncate
        x, x_dot, theta, theta_dot = state
        return (int(theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0) if episode % 2
                else int(rng.integers(2)))
    rows = side_by_side(CartPole(**params), gym_cartpole(gym, **params), policy,
                        lambda action: action, 1200)
    assert all(row[2] == 1.0 for row in rows) and any(row[3] for row in rows)
    assert any(row[4] for row in rows) or params != PAPER_EXPERTS["CartPole"]["agent"]


def test_pendulum_v0_and_v1_differ_only_when_the_speed_clip_acts():
    clipped, free = [], []
    for version in ("v0", "v1"):
        env = Pendulum(length=0.3, version=version)   # short rod, full torque: clip hit soon
        env.state = (math.pi, 0.0)
        clipped.append([env.step(4)[0] for _ in range(50)])
        env = Pendulum(version=version)               # small swing, no torque: |θ̇| << 8
        env.state = (0.5, 0.0)
        free.append([env.step(2)[0] for _ in range(200)])
    assert np.max(np.abs(np.subtract(*clipped))) > 0.1
    assert np.max(np.abs(np.subtract(*free))) == 0.0


@pytest.mark.parametrize("name, options", [
    ("Pendulum", None), ("Pendulum", {"x_init": 0.1, "y_init": 0.0}), ("Pendulum", {"y_init": 3}),
    ("CartPole", None), ("CartPole", {"low": -0.2, "high": 0.1}), ("CartPole", {"high": 0.0})])
def test_reset_starts_and_observation_bounds_equal_gymnasiums(name, options):
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    from gymnasium.envs.classic_control import CartPoleEnv, PendulumEnv
    ours, theirs = make(name), (PendulumEnv if name == "Pendulum" else CartPoleEnv)()
    for seed in (0, 9, 2**31 + 5):
        ours.reset(seed=seed, options=options)
        theirs.reset(seed=seed, options=options)
        np.testing.assert_array_equal(ours.state, theirs.state)
        ours.reset(options=options)   # unseeded resets continue the Generator in both
        theirs.reset(options=options)
        np.testing.assert_array_equal(ours.state, theirs.state)
    space, their_space = ours.observation_space, theirs.observation_space
    assert space.shape == their_space.shape and space.dtype == np.float64
    # Gymnasium stores float32 bounds: ours rounded to float32 equal them exactly
    assert np.array_equal(space.high.astype(np.float32), their_space.high)
    assert np.array_equal(space.low.astype(np.float32), their_space.low)


# ---- Spaces ----
def test_discrete_samples_equal_gymnasiums_for_the_same_seed():
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    for ours, theirs in ((envs.Discrete(5), gym.spaces.Discrete(5)),
                         (envs.Discrete(3, start=-1), gym.spaces.Discrete(3, start=-1))):
        assert ours.seed(42) == theirs.seed(42) == 42
        assert [ours.sample() for _ in range(200)] == [int(theirs.sample()) for _ in range(200)]


def test_spaces_attributes_and_repr():
    space = envs.Discrete(3, start=-1)
    assert (space.n, space.start, space.shape, space.dtype) == (3, -1, (), np.int64)
    assert repr(space) == "Discrete(3, start=-1)" and repr(envs.Discrete(2)) == "Discrete(2)"
    box = CartPole().observation_space
    assert repr(box).startswith("Box([-4.8 ") and repr(box).endswith("inf], (4,), float64)")
    assert (box.shape, box.dtype) == ((4,), np.float64) and box.high[0] == 4.8
    box = envs.Box([0, -1], [1, 2])   # integer bounds become float64
    assert (box.low.dtype, box.high.dtype, box.dtype, box.shape) == (np.float64,) * 3 + ((2,),)
    assert box.low.tolist() == [0.0, -1.0] and box.high.tolist() == [1.0, 2.0]
    assert envs.Box([1.0], [1.0]).shape == (1,)          # a point is a box


def test_space_seed_returns_the_seed_none_draws_one_and_samples_repeat():
    space = envs.Discrete(3)
    assert space.sample() in (0, 1, 2)   # a new space samples before any seed
    drawn = space.seed()
    assert isinstance(drawn, int) and drawn > 2**32
    first = [space.sample() for _ in range(20)]
    assert space.seed(drawn) == drawn and [space.sample() for _ in range(20)] == first
    for name, n in (("Pendulum", 5), ("CartPole", 2)):
        space = make(name).action_space
        space.seed(7)
        first = [space.sample() for _ in range(300)]
        assert space.seed(7) == 7 and [space.sample() for _ in range(300)] == first
        assert sorted(set(first)) == list(range(n)) and {type(a) for a in first} == {int}


# Gymnasium's Discrete.contains rule, which step follows: a Python int (True is 1), a NumPy
# integer scalar or 0-d integer array, in range; not a float, bool_, string, None or 1-d array
ACTIONS = [(0, True), (4, True), (np.int64(2), True), (np.uint8(0), True), (np.array(3), True),
           (True, True), (-1, False), (5, False), (1.0, False), (np.bool_(True), False),
           ("1", False), (None, False), (np.float64(1.0), False), (np.array([1]), False)]


def test_step_accepts_exactly_the_integer_actions_in_range_as_ints():
    env, plain = Pendulum(), Pendulum()
    for action, accepted in ACTIONS:
        env.state = plain.state = (1.0, 0.5)
        try:
            obs, reward = env.step(action)[:2]
        except (TypeError, ValueError):   # refused: the episode did not advance
            assert not accepted, action
            assert env.state == (1.0, 0.5) and env.elapsed_steps == 0
            continue
        assert accepted, action
        plain_obs, plain_reward = plain.step(int(action))[:2]   # as the same Python int
        assert obs.tolist() == plain_obs.tolist() and reward == plain_reward


def test_the_actions_step_accepts_are_those_gymnasiums_discrete_contains():
    gym = pytest.importorskip("gymnasium", reason=GYM_REASON)
    for action, accepted in ACTIONS:
        assert gym.spaces.Discrete(5).contains(action) == accepted, action


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_observations_stay_in_the_space_and_rewards_in_their_bounds(name):
    env, space = make(name), make(name).observation_space
    obs, _ = env.reset(seed=0)
    observations, rewards = [obs], []
    for t in range(400):   # Pendulum: bang-bang pumps |θ̇| to the ±8 clip
        obs, reward, terminated, truncated, _ = env.step(
            (4 if obs[2] >= 0 else 0) if name == "Pendulum" else t % 2)
        observations, rewards = observations + [obs], rewards + [reward]
        obs = env.reset()[0] if terminated or truncated else obs
    observations = np.array(observations)
    assert observations.shape == (401,) + space.shape and observations.dtype == space.dtype
    assert np.all(space.low <= observations) and np.all(observations <= space.high)
    assert all(REWARD_MIN <= r <= 0.0 if name == "Pendulum" else r == 1.0 for r in rewards)
    assert name == "CartPole" or np.abs(observations[:, 2]).max() == 8.0   # the speed clip


def test_pendulum_rewards_reach_both_bounds():
    env = Pendulum()
    env.state = (math.pi, 8.0)                   # hanging down at full speed, full torque
    assert env.step(4)[1] == pytest.approx(REWARD_MIN, abs=1e-12)
    env.state = (0.0, 0.0)                       # upright at rest, no torque
    assert env.step(2)[1] == 0.0 and round(REWARD_MIN, 7) == -16.2736044


def test_pendulum_reward_equals_gymnasiums_bit_for_bit_at_any_angle():
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    from gymnasium.envs.classic_control import PendulumEnv
    ours, theirs = Pendulum(), PendulumEnv()
    theirs.reset(seed=0)
    for theta, theta_dot in np.random.default_rng(0).uniform(-8.0, 8.0, (200, 2)) * (3, 1):
        ours.state, theirs.state = (theta, theta_dot), np.array([theta, theta_dot])
        assert ours.step(4)[1] == theirs.step([2.0])[1]   # θ wrapped as Gymnasium wraps it


# ---- A real gymnasium.Env: gymnasium.make, check_env, the registry, wrappers ----
@needs_matplotlib   # check_env renders in each of the render modes
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_passes_with_only_the_infinite_bound_warnings(env_id):
    gym = gymnasium()
    from gymnasium.utils.env_checker import check_env
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(env_id, length=1.2).unwrapped)
    # not counted: human mode's "no window" (no display here), gym.make's "Pendulum-v0 is old"
    messages = [str(w.message) for w in caught if w.category is not DeprecationWarning
                and "shows no window" not in str(w.message)]
    expected = 2 if "CartPole" in env_id else 0   # x_dot, theta_dot unbounded, as Gymnasium's
    assert len(messages) == expected and all("infinity" in m for m in messages)


def play(env, seed, n_steps):
    """(state..., reward, terminated, truncated) after each step; the action is random three
    steps in ten, else a linear controller on the state."""
    rng, out = np.random.default_rng(seed), []
    env.reset(seed=seed)
    for _ in range(n_steps):
        state = np.array(env.unwrapped.state)
        action = int(rng.integers(2)) if rng.random() < 0.3 else int(
            np.dot([0.05, 0.1, 1.0, 0.5][:len(state)], state) > 0)
        _, reward, terminated, truncated, _ = env.step(action)
        out.append((*env.unwrapped.state, float(reward), terminated, truncated))
        if terminated or truncated:
            env.reset()
    return out


@pytest.mark.parametrize("env_id, params", [(IDS[0], {})] + [
    (env_id, {key: values[0]}) for env_id in IDS
    for key, values in PAPER_EXPERTS[env_id[8:-3]]["experts"].items()], ids=str)
def test_gymnasium_make_builds_a_gymnasium_env_equal_to_envs_make(env_id, params):
    gym, name = gymnasium(), env_id[8:-3]
    env = gym.make(f"envs:{env_id}", **params)   # with each Table 1 parameter
    assert isinstance(env.unwrapped, gym.Env) and isinstance(env.unwrapped, getattr(envs, name))
    assert all(getattr(env.unwrapped, key) == value for key, value in params.items())
    extra = {"torques": (-2.0, 2.0)} if name == "Pendulum" else {}   # ±2: the speed clip acts
    ours = play(gym.make(env_id, **params, **extra), 3, 600 if extra else 1500)
    version = {"version": env_id[-2:]} if extra else {}
    plain = make(name, **params, **extra, **version, max_steps=env.spec.max_episode_steps)
    assert ours == play(plain, 3, 600 if extra else 1500)
    assert any(row[-1] for row in ours) or name == "CartPole" and params   # TimeLimit's
    assert name == "Pendulum" or any(row[-2] for row in ours)


@needs_matplotlib
def test_gymnasium_wrappers_record_return_truncate_and_collect_frames():
    gym = gymnasium()
    env = gym.wrappers.RenderCollection(gym.wrappers.RecordEpisodeStatistics(
        gym.make("smmotil/Pendulum-v1", render_mode="rgb_array", max_episode_steps=7)))
    env.reset(seed=0)
    rewards, truncated = [], False
    while not truncated:
        _, reward, _, truncated, info = env.step(4)
        rewards.append(reward)
    assert info["episode"]["l"] == 7 and info["episode"]["r"] == pytest.approx(sum(rewards))
    frames = env.render()
    assert len(frames) == 8 and frames[0].shape == (500, 500, 3) and frames[0].dtype == np.uint8


def test_importing_envs_registers_the_three_ids_with_gymnasiums_limits_and_spaces():
    gym = gymnasium()
    assert [(s.entry_point, s.max_episode_steps, s.reward_threshold, s.kwargs)
            for s in map(gym.spec, IDS)] == [
        ("envs:GymnasiumCartPole", 500, 475.0, {"max_steps": None}),
        ("envs:GymnasiumPendulum", 200, None, {"version": "v0", "max_steps": None}),
        ("envs:GymnasiumPendulum", 200, None, {"version": "v1", "max_steps": None})]
    for env_id, cls in zip(IDS, (CartPole, Pendulum, Pendulum)):
        env, ours = gym.make(env_id).unwrapped, cls()
        assert type(env) is getattr(envs, f"Gymnasium{cls.__name__}")   # a name pickle finds
        assert type(env).__qualname__ == f"Gymnasium{cls.__name__}" and isinstance(env, cls)
        assert env.action_space == gym.spaces.Discrete(ours.n_actions)
        assert env.observation_space == gym.spaces.Box(
            ours.observation_space.low, ours.observation_space.high, dtype=np.float64)
    env = gym.make(IDS[2], continuous=True).unwrapped
    assert env.action_space == gym.spaces.Box(-2.0, 2.0, (1,), dtype=np.float64)


def run_python(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          cwd=envs.__file__.rsplit("/", 1)[0] or ".", timeout=120).stdout


def test_import_envs_works_with_numpy_alone_doctests_included():
    code = ("import sys; sys.modules['gymnasium'] = sys.modules['matplotlib'] = None  # absent\n"
            "import doctest, envs\n"
            "env = envs.make('CartPole'); env.reset(seed=0); env.step(1)\n"
            "print(hasattr(envs, 'GymnasiumCartPole'), *doctest.testmod(envs), env)")
    classes, failed, attempted = run_python(code).split()[:3]
    assert (classes, failed) == ("False", "0") and int(attempted) >= 12   # every example ran


@pytest.mark.slow   # this whole file again, in a fresh interpreter
def test_copied_beside_envs_py_this_file_runs_with_numpy_and_pytest_alone(tmp_path):
    for path in (envs.__file__, __file__):
        shutil.copy(path, tmp_path)
    # gymnasium and matplotlib made absent before pytest imports this file; this test left out
    code = ("import sys; sys.modules['gymnasium'] = sys.modules['matplotlib'] = None\n"
            "import pytest\n"
            "sys.exit(pytest.main(['-q', '-rs', '-p', 'no:cacheprovider', '-m', 'not slow', '-k',"
            " 'not runs_with_numpy_and_pytest_alone', '" + pathlib.Path(__file__).name + "']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=600).stdout
    tally = out.splitlines()[-1]
    assert re.search(r"\d+ passed", tally) and re.search(r"\d+ skipped", tally), out
    assert "failed" not in tally and "error" not in tally, out
    reasons = [line for line in out.splitlines() if line.startswith("SKIPPED")]
    assert reasons and all("gymnasium" in r or "matplotlib" in r for r in reasons), reasons


def test_gymnasium_make_module_form_imports_and_registers_envs():
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    code = ("import gymnasium; env = gymnasium.make('envs:smmotil/CartPole-v1', length=1.2); "
            "print(env.unwrapped.length, env.unwrapped.max_steps)")
    assert run_python(code).split() == ["1.2", "None"]


@pytest.mark.parametrize("first", ["import envs; import gymnasium", "import gymnasium; import envs"])
def test_gymnasium_make_and_pprint_registry_work_in_either_import_order(first):
    pytest.importorskip("gymnasium", reason=GYM_REASON)
    code = (f"{first}; gymnasium.pprint_registry(); "
            "print(gymnasium.make('envs:smmotil/Pendulum-v1', length=1.2).unwrapped.length)")
    out = run_python(code)
    assert all(env_id.split("/")[1] in out.split("===== smmotil =====")[1] for env_id in IDS)
    assert out.split()[-1] == "1.2"


def stepped(env, n, seed=0):
    """``env`` reset with ``seed`` and stepped ``n`` times with sampled actions, mid-episode."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(n):
        if any(env.step(env.action_space.sample())[2:4]):
            env.reset()
    return env


def continue_from(env, n=30):
    """Observations and rewards of ``n`` more steps (a reset if the episode ended)."""
    out = []
    for _ in range(n):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append((obs.tolist(), float(reward)))
        if terminated or truncated:
            out.append(env.reset()[0].tolist())
    return out


@needs_matplotlib
@pytest.mark.parametrize("env_id", IDS + ["continuous"])
def test_pickled_stepped_env_continues_identically_and_its_spec_serialises(env_id):
    gym = gymnasium()
    import pickle
    env = gym.make("smmotil/Pendulum-v1" if env_id == "continuous" else env_id,
                   render_mode="rgb_array", length=1.2,
                   **({"continuous": True} if env_id == "continuous" else {}))
    stepped(env, 150).render()                      # a drawn figure is left out of the pickle
    copy, plain = pickle.loads(pickle.dumps(env)), pickle.loads(pickle.dumps(env.unwrapped))
    assert type(plain) is type(env.unwrapped) and plain.state == env.unwrapped.state
    assert continue_from(copy) == continue_from(env)        # np_random's state went along
    assert copy.render().shape == env.render().shape
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    assert spec == env.spec and gym.make(spec).unwrapped.length == 1.2


@needs_matplotlib
@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_plain_envs_pickle_mid_episode_and_continue_identically(name):
    import pickle
    env = stepped(make(name, render_mode="rgb_array", max_steps=None), 40)
    env.render()
    copy = pickle.loads(pickle.dumps(env))
    assert repr(copy) == repr(env) and continue_from(copy) == continue_from(env)


def test_continuous_pendulum_equals_gymnasium_pendulum_v1_bit_for_bit_with_float64_torques():
    gym = gymnasium()
    for ours in (Pendulum(continuous=True), gym.make("smmotil/Pendulum-v1", continuous=True)):
        theirs = gym.make("Pendulum-v1")
        assert ours.action_space.shape == (1,) and ours.action_space.dtype == np.float64
        np.testing.assert_array_equal(ours.action_space.high, theirs.action_space.high)
        rng = np.random.default_rng(1)
        for seed in range(3):
            obs, their_obs = ours.reset(seed=seed)[0], theirs.reset(seed=seed)[0]
            done = False
            while not done:
                assert obs.dtype == np.float64 and np.array_equal(obs.astype(np.float32),
                                                                  their_obs)
                action = rng.uniform(-2.0, 2.0, size=1)          # float64 torques
                obs, reward, terminated, truncated, _ = ours.step(action)
                their_obs, their_reward, *flags, _ = theirs.step(action)
                assert reward == their_reward and [terminated, truncated] == flags
                assert ours.unwrapped.state == tuple(theirs.unwrapped.state)
                done = truncated


def test_continuous_pendulum_equals_gymnasium_pendulum_v1_on_out_of_range_and_float32_torques():
    gym = gymnasium()
    rng = np.random.default_rng(2)
    for dtype in (np.float64, np.float32, np.int64):     # NumPy's promotion, as in Gymnasium
        for ours in (Pendulum(continuous=True), gym.make("smmotil/Pendulum-v1", continuous=True)):
            theirs, clipped = gym.make("Pendulum-v1"), 0
            for seed in range(3):
                assert np.array_equal(ours.reset(seed=seed)[0].astype(np.float32),
                                      theirs.reset(seed=seed)[0])
                for t in range(200):            # far out, at the bounds, just beyond them
                    u = [rng.uniform(-4.0, 4.0), 2.0, -2.0, 2.0000002, 3.0][t % 5]
                    action = np.array([u], dtype=dtype)
                    obs, reward, terminated, truncated, _ = ours.step(action)
                    their_obs, their_reward, *flags, _ = theirs.step(action)
                    assert reward == their_reward and [terminated, truncated] == flags
                    assert ours.unwrapped.state == tuple(theirs.unwrapped.state)
                    assert np.array_equal(obs.astype(np.float32), their_obs)
                    clipped += abs(float(action[0])) > 2.0
            assert clipped > 100                          # the clip acted


def test_the_continuous_pendulum_clips_as_gymnasium_and_refuses_non_finite_torques():
    env = started("Pendulum", continuous=True)
    assert (env.action_space.low.tolist(), env.action_space.high.tolist()) == ([-2.0], [2.0])
    for beyond, bound in ((3.0, 2.0), (-1e9, -2.0), (np.float32(2.0000002), 2.0)):
        env.state = (1.0, 0.5)
        clipped = env.step(np.array([beyond]))
        env.state = (1.0, 0.5)
        at_bound = env.step(np.array([bound], dtype=np.asarray(beyond).dtype))
        assert str(at_bound) == str(clipped)               # the same step as u = ±2
    env.state = (1.0, 0.5)
    for torque in (math.nan, math.inf, -math.inf):        # not clipped silently
        with pytest.raises(ValueError, match=r"\baction\b.*finite"):
            env.step([torque])
        assert env.state == (1.0, 0.5) and env.elapsed_steps == 0


# ---- Seeding, episodes, state, parameters ----
def test_same_seed_gives_identical_trajectories():
    for name in ("Pendulum", "CartPole"):
        assert play(make(name), 3, 500) == play(make(name), 3, 500) != play(make(name), 4, 500)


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


def test_reset_options_may_give_a_point_and_a_refused_reset_changes_nothing():
    env = CartPole()   # a one-point box is allowed
    assert env.reset(seed=0, options={"low": 0.1, "high": 0.1})[0].tolist() == [0.1] * 4
    widest = sys.float_info.max / 2       # the widest Pendulum box: its width is still finite
    assert abs(started("Pendulum").reset(options={"x_init": widest})[0][0]) <= 1.0
    with pytest.raises(ValueError, match="x_init"):
        Pendulum().reset(options={"x_init": np.nextafter(widest, math.inf)})
    state, rng = env.state, env.np_random
    with pytest.raises(ValueError):
        env.reset(seed=1, options={"low": 1.0, "high": 0.0})
    assert env.state == state and env.np_random is rng


def longest_episode(env, state, depth):
    """Most steps any action sequence of length <= depth lasts from ``state`` (the
    terminating step counted); exhaustive search."""
    best = 0
    for action in range(env.n_actions if depth else 0):
        env.state = state
        terminated = env.step(action)[2]
        best = max(best, 1 if terminated else 1 + longest_episode(env, env.state, depth - 1))
    return best


def test_cartpole_masscart_0001_one_push_spins_the_pole_and_no_episode_passes_step_2():
    env, zero = CartPole(masscart=0.001), (0.0, 0.0, 0.0, 0.0)
    env.state = zero
    assert env.step(1)[1:3] == (1.0, False) and round(env.state[3], 1) == -11.5
    assert longest_episode(CartPole(masscart=0.001), zero, depth=8) == 2
    assert longest_episode(CartPole(masscart=1.0), zero, depth=8) == 8   # the agent's cart


@pytest.mark.parametrize("name, dim, n_state, fps", [("Pendulum", 3, 2, 20),
                                                     ("CartPole", 4, 4, 50)])
def test_env_attributes_observations_and_states_have_gymnasiums_types(name, dim, n_state, fps):
    env = make(name)
    assert env.metadata == {"render_modes": ["human", "rgb_array"], "render_fps": fps}
    assert env.spec is None and env.unwrapped is env and env.render_mode is None
    assert env.elapsed_steps == 0                         # before the first reset
    assert env.observation_space.shape == (dim,) and env.observation_space.dtype == float
    obs, info = env.reset(seed=0)
    assert (obs.dtype, obs.shape, env.obs_dim, info) == (np.float64, (dim,), dim, {})
    obs, reward, terminated, truncated, info = env.step(0)
    assert (obs.dtype, obs.shape, type(reward), type(terminated), type(truncated), info) == (
        np.float64, (dim,), float, bool, bool, {})
    before = env.state
    obs[:] = 99.0   # the caller owns the array: the env state must not change
    assert env.state == before and len(before) == len(env.STATE_NAMES) == n_state
    env.state = np.arange(n_state)   # an assigned state is kept as plain floats
    assert env.state == tuple(range(n_state)) and {type(v) for v in env.state} == {float}


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_truncation_at_max_steps_then_step_raises_until_reset(name):
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        make(name).step(0)
    env = make(name, max_steps=5)
    env.state = (0.0,) * len(env.STATE_NAMES)   # CartPole: 5 steps from rest stay inside
    assert [env.step(0)[2:4] for _ in range(5)] == [(False, False)] * 4 + [(False, True)]
    assert env.elapsed_steps == 5
    with pytest.raises(RuntimeError, match="truncated at step 5"):
        env.step(0)
    env.reset()
    assert env.elapsed_steps == 0 and env.step(0)[3] is False
    one = started(name, max_steps=1)   # the shortest episode allowed
    assert one.step(0)[2:4] == (False, True) and one.max_steps == 1


def test_cartpole_termination_is_strict_at_both_thresholds_and_step_then_raises():
    env = CartPole()
    x_max, theta_max = env.x_threshold, env.theta_threshold_radians
    assert (x_max, theta_max) == (2.4, 12 * 2 * math.pi / 360)
    flags = []
    for x, theta in [(x_max, 0.0), (-x_max, 0.0), (0.0, theta_max), (0.0, -theta_max),
                     (x_max + 1e-12, 0.0), (0.0, -theta_max - 1e-12)]:
        env.state = (x, 0.0, theta, 0.0)   # at rest: the step leaves x and θ exactly in place
        flags.append(env.step(0)[2:4])
    assert flags == [(False, False)] * 4 + [(True, False)] * 2
    with pytest.raises(RuntimeError, match="terminated at step 1"):
        env.step(1)


def test_derived_quantities_follow_parameters():
    env, pend = CartPole(length=1.2, masscart=5.0, masspole=0.2), Pendulum(length=0.5, mass=2.0)
    assert (env.total_mass, env.polemass_length) == pytest.approx((5.2, 0.24), abs=1e-15)
    assert (pend.torque_coefficient, pend.gravity_coefficient) == pytest.approx((6.0, 30.0))
    for env, n in ((env, 2), (pend, 5), (Pendulum(torques=WIDE_TORQUES), 7)):
        assert (env.n_actions, env.action_space.n, type(env.n_actions)) == (n, n, int)


@pytest.mark.parametrize("name, params, text", [
    ("Pendulum", {}, "Pendulum(length=1.0, mass=1.0, gravity=10.0, torques=(-2.0, -1.0, 0.0, 1.0, "
     "2.0), continuous=False, max_steps=200, version='v1')"),
    ("Pendulum", dict(length=0.5, gravity=0.5, max_steps=7, version="v0"), "Pendulum(length=0.5, "
     "mass=1.0, gravity=0.5, torques=(-2.0, -1.0, 0.0, 1.0, 2.0), continuous=False, max_steps=7, "
     "version='v0')"),
    ("Pendulum", dict(continuous=True), "Pendulum(length=1.0, mass=1.0, gravity=10.0, "
     "torques=None, continuous=True, max_steps=200, version='v1')"),
    ("CartPole", {}, "CartPole(length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, "
     "max_steps=200)"),
    ("CartPole", dict(masspole=0.5, gravity=0.5, max_steps=None),
     "CartPole(length=0.5, masscart=1.0, masspole=0.5, gravity=0.5, max_steps=None)")])
def test_repr_lists_every_parameter_and_the_defaults_are_gymnasiums(name, params, text):
    assert repr(make(name, **params)) == text


def test_paper_experts_table_is_table_1():
    assert PAPER_EXPERTS == {
        "Pendulum": {"agent": {"length": 1.0, "mass": 1.0}, "experts": {
            "length": (0.3, 0.5, 1.2, 1.5, 1.7), "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}},
        "CartPole": {"agent": {"length": 0.5, "masscart": 1.0}, "experts": {
            "length": (0.1, 0.3, 1.2, 1.5, 2.0), "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}}}
    assert expert_params("CartPole", "masscart")[0] == {"length": 0.5, "masscart": 0.001}
    expert_params("Pendulum", "mass")[0]["length"] = 2.0   # a fresh dict: the table stays
    assert PAPER_EXPERTS["Pendulum"]["agent"]["length"] == 1.0


# ---- Rendering: render() draws with draw(), whose pose is in metres ----
def frame(name, state, **params):
    env = make(name, render_mode="rgb_array", **params)
    env.state = state
    return env.render()


def blue_centre(image):
    """Mean (column, row) of the rod's "C0"-blue pixels, as fractions of the frame's size."""
    rows, columns = np.nonzero((image[:, :, 2] > 150) & (image[:, :, 0] < 100))
    return columns.mean() / image.shape[1], rows.mean() / image.shape[0]


@needs_matplotlib
def test_render_rgb_array_frames_have_frame_size_and_follow_the_state_once_reset():
    assert Pendulum.frame_size == (500, 500) and CartPole.frame_size == (600, 400)
    others = {"figure.dpi": 40, "figure.figsize": (2.0, 3.0), "lines.linewidth": 9.0,
              "lines.linestyle": ":", "lines.markersize": 20.0, "lines.solid_capstyle": "butt"}
    for name, state in (("Pendulum", (0.4, 0.0)), ("CartPole", (0.5, 0.0, 0.1, 0.0))):
        with pytest.warns(UserWarning, match=r"\brender_mode=None\b"):   # as Gymnasium's
            assert started(name).render() is None
        with pytest.raises(RuntimeError, match=r"\breset\b"):
            make(name, render_mode="rgb_array").render()
        image = frame(name, state)
        assert image.dtype == np.uint8 and image.shape == make(name).frame_size[::-1] + (3,)
        with matplotlib.rc_context(others):    # matplotlib's defaults change nothing
            np.testing.assert_array_equal(frame(name, state), image)
    # θ counter-clockwise: θ = +π/2 puts the rod tip on the left, θ = -π/2 on the right, of
    # the pivot at the frame's centre (draw fills the frame)
    left, right = (blue_centre(frame("Pendulum", (t, 0.0))) for t in (math.pi / 2, -math.pi / 2))
    assert left[0] < 0.4 and right[0] > 0.6
    assert (left[1], right[1]) == pytest.approx((0.5, 0.5), abs=0.01)
    env = started("CartPole", render_mode="rgb_array")
    first = env.render()
    for t in range(10):
        env.step(t % 2)
    assert not np.array_equal(first, env.render())
    env.close()
    assert env.render().shape == (400, 600, 3)   # a closed env draws again on demand


def is_gray(color):
    red, green, blue = matplotlib.colors.to_rgb(color)
    return red == green == blue and 0 < red < 1


@needs_matplotlib
@pytest.mark.parametrize("length, theta", [(0.7, 0.3), (0.4, -2.0)])
def test_pendulum_draw_puts_the_rod_tip_at_length_from_the_pivot(length, theta):
    ax = Figure().add_subplot()
    rod, = Pendulum(length=length).draw(ax)(np.array([math.cos(theta), math.sin(theta), 0.0]))
    tip = (-length * math.sin(theta), length * math.cos(theta))     # θ counter-clockwise
    np.testing.assert_allclose(rod.get_xydata(), [(0.0, 0.0), tip], atol=1e-12)
    assert (rod.get_color(), rod.get_linewidth(), rod.get_solid_capstyle()) == ("C0", 4, "round")
    pivot, = [line for line in ax.lines if line is not rod]          # a gray 4-point dot
    assert (pivot.get_xydata().tolist(), pivot.get_marker(), pivot.get_markersize()) == (
        [[0, 0]], "o", 4)
    assert is_gray(pivot.get_color())
    assert ax.get_xlim() == ax.get_ylim() == pytest.approx((-1.2 * length, 1.2 * length))
    assert ax.get_aspect() == 1.0 and not ax.axison                  # metres, a blank scene


@needs_matplotlib
@pytest.mark.parametrize("length, x_cart, theta", [(0.3, 1.0, 0.2), (2.0, -0.5, -0.1)])
def test_cartpole_draw_puts_the_cart_at_x_and_the_pole_tip_2_l_away(length, x_cart, theta):
    ax = Figure().add_subplot()
    cart, pole = CartPole(length=length).draw(ax)(np.array([x_cart, 0.0, theta, 0.0]))
    assert (cart.get_x(), cart.get_y(), cart.get_width(), cart.get_height()) == pytest.approx(
        (x_cart - 0.2, -0.12, 0.4, 0.24))                             # 0.4 m x 0.24 m at (x, 0)
    tip = (x_cart + 2 * length * math.sin(theta), 2 * length * math.cos(theta))
    np.testing.assert_allclose(pole.get_xydata(), [(x_cart, 0.0), tip], atol=1e-12)
    assert (pole.get_color(), pole.get_linewidth()) == ("C0", 4)
    assert matplotlib.colors.to_rgba(cart.get_facecolor()) == (0, 0, 0, 1)   # black
    track, = [line for line in ax.lines if line is not pole]   # a gray 0.8-point line at y = 0
    assert (list(track.get_ydata()), track.get_linewidth()) == ([0, 0], 0.8)
    assert is_gray(track.get_color())
    assert ax.get_xlim() == pytest.approx((-2.88, 2.88))             # ±1.2 x_threshold
    assert ax.get_ylim() == pytest.approx((-0.3, 2.2 * length))
    assert ax.get_aspect() == 1.0 and not ax.axison                  # metres, a blank scene


@needs_matplotlib
@pytest.mark.parametrize("name, fps", [("Pendulum", 20), ("CartPole", 50)])
def test_render_human_shows_reset_and_step_in_a_window_close_closes(name, fps, monkeypatch):
    plt.switch_backend("agg")   # made a window backend below: its canvas names its GUI
    monkeypatch.setattr(FigureCanvasAgg, "required_interactive_framework", "qt")
    pauses, before = [], set(plt.get_fignums())
    monkeypatch.setattr(plt, "pause", pauses.append)
    env = make(name, render_mode="human")
    with matplotlib.rc_context({"figure.dpi": 40, "figure.figsize": (2.0, 3.0)}):
        env.reset(seed=0)                              # reset draws, as Gymnasium's
    assert env.step(0)[3] is False and env.render() is None
    assert pauses == [1 / fps] * 3                     # each frame shown for 1 / fps
    (number,) = set(plt.get_fignums()) - before
    window = plt.figure(number)   # frame_size pixels, at 100 dpi whatever the defaults
    assert (window.dpi, *window.get_size_inches() * 100) == pytest.approx((100, *env.frame_size))
    other = plt.figure()                               # the current figure is not the env's
    env.close()
    env.close()                                        # a second close is harmless
    make(name, render_mode="human").close()            # nothing drawn: others stay open
    assert not plt.fignum_exists(number) and plt.fignum_exists(other.number)
    plt.close(other)


@needs_matplotlib
def test_render_human_without_a_window_warns_once_and_does_not_wait(monkeypatch):
    plt.switch_backend("agg")   # no display: Agg, whose canvas has no GUI
    pauses = []
    monkeypatch.setattr(plt, "pause", pauses.append)
    env = make("CartPole", render_mode="human")
    with pytest.warns(UserWarning, match="human") as caught:
        env.reset(seed=0)
        for _ in range(5):
            env.step(0)
    assert len(caught) == 1 and pauses == []
    env.close()


# ---- Bad input: the exception type, and a message naming the argument and the value given ----
PHYSICAL = ([("Pendulum", arg) for arg in ("length", "mass", "gravity")]
            + [("CartPole", arg) for arg in ("length", "masscart", "masspole", "gravity")])
V, T = ValueError, TypeError
BAD = [  # (call, exception, the argument named, its expectation's key term, the value given)
    *[(f"{n}({a}=0.0)", V, a, "positive", "0.0") for n, a in PHYSICAL],
    ("Pendulum(length=-1.0)", V, "length", "positive", "-1.0"),
    ("Pendulum(mass=nan)", V, "mass", "finite", "nan"),
    ("CartPole(masscart=inf)", V, "masscart", "finite", "inf"),
    ("CartPole(gravity='9.8')", T, "gravity", "number", "'9.8'"),
    ("CartPole(masspole=True)", T, "masspole", "number", "True"),
    ("Pendulum(max_steps=0)", V, "max_steps", ">= 1", "0"),
    ("CartPole(max_steps=1.5)", T, "max_steps", "integer", "1.5"),
    ("Pendulum(max_steps=True)", T, "max_steps", "integer", "True"),
    ("Pendulum(torques=())", V, "torques", "non-empty", "()"),
    ("Pendulum(torques=2.0)", T, "torques", "sequence", "2.0"),
    ("Pendulum(torques='abc')", T, "torques", "sequence", "'abc'"),
    ("Pendulum(torques=(1.0, '2'))", T, "torques[1]", "number", "'2'"),
    ("Pendulum(torques=(0.0, nan))", V, "torques[1]", "finite", "nan"),
    ("Pendulum(version='v2')", V, "version", "('v0', 'v1')", "'v2'"),
    ("Pendulum(version=1)", V, "version", "('v0', 'v1')", "1"),
    ("CartPole(render_mode='rgb')", V, "render_mode", "['human', 'rgb_array']", "'rgb'"),
    ("make('Acrobot')", V, "name", "('Pendulum', 'CartPole')", "'Acrobot'"),
    ("make(None)", V, "name", "('Pendulum', 'CartPole')", "None"),
    ("expert_params('Acrobot', 'length')", V, "name", "('Pendulum', 'CartPole')", "'Acrobot'"),
    ("expert_params('Pendulum', 'masscart')", V, "varied", "('length', 'mass')", "'masscart'"),
    ("expert_params('CartPole', None)", V, "varied", "('length', 'masscart')", "None"),
    ("started('Pendulum').step(1.0)", T, "action", "range(0, 5)", "1.0"),
    ("started('CartPole').step(2)", V, "action", "range(0, 2)", "2"),
    ("setattr(Pendulum(), 'state', (1.0,))", V, "Pendulum.state", "length-2", "(1.0,)"),
    ("setattr(Pendulum(), 'state', 3.0)", T, "Pendulum.state", "length-2", "3.0"),
    ("setattr(Pendulum(), 'state', (nan, 0.0))", V, "theta", "finite", "nan"),
    ("setattr(Pendulum(), 'state', (0.0, 'a'))", T, "theta_dot", "number", "'a'"),
    ("setattr(CartPole(), 'state', (0.0,) * 3)", V, "CartPole.state", "length-4",
     "(0.0, 0.0, 0.0)"),
    ("CartPole().reset(seed=-1)", V, "seed", ">= 0", "-1"),
    ("Pendulum().reset(seed=1.5)", T, "seed", "integer", "1.5"),
    ("Discrete(2).seed(-1)", V, "seed", ">= 0", "-1"),
    ("CartPole().reset(options=[('low', 0.0)])", T, "options", "dict", "[('low', 0.0)]"),
    ("CartPole().reset(options={'x_init': 1.0})", V, "options", "('low', 'high')", "'x_init'"),
    ("CartPole().reset(options={'low': '0'})", T, "options['low']", "number", "'0'"),
    ("CartPole().reset(options={'high': nan})", V, "options['high']", "finite", "nan"),
    ("CartPole().reset(options={'low': 0.1, 'high': 0.0})", V, "options['low']",
     "options['high']", "0.1"),
    ("CartPole().reset(seed=0, options={'low': -1e308, 'high': 1e308})", V, "options", "finite",
     "1e+308"),
    ("Pendulum().reset(options={'y_init': 1e308})", V, "options['y_init']", ">= 0", "1e+308"),
    ("Pendulum().reset(options={'low': 0.0})", V, "options", "('x_init', 'y_init')", "'low'"),
    ("Pendulum().reset(options={'x_init': -0.1})", V, "options['x_init']", ">= 0", "-0.1"),
    ("Pendulum().reset(options={'y_init': None})", T, "options['y_init']", "number", "None"),
    ("Discrete(0)", V, "n", ">= 1", "0"), ("Discrete(2.5)", T, "n", "integer", "2.5"),
    ("Discrete(2, start=0.5)", T, "start", "integer", "0.5"),
    ("Box([0.0, 1.0], [1.0])", V, "low", "one length", "[1.0]"),
    ("Box([1.0], [0.0])", V, "low", "low <= high", "[1.0]"),
    ("Box([nan], [1.0])", V, "low", "NaN", "[nan]"), ("Box([0.0], [nan])", V, "high", "NaN", "[nan]"),
    ("Box(0.0, 1.0)", V, "low", "vectors", "0.0"),
    ("setattr(Pendulum(), 'np_random', 3)", T, "np_random", "numpy.random.Generator", "3"),
    ("Pendulum(continuous=1)", T, "continuous", "bool", "1"),
    ("Pendulum(continuous=True, torques=(1.0,))", V, "torques", "continuous=True", "(1.0,)"),
    ("started('Pendulum', continuous=True).step(2.5)", V, "action", "shape-(1,)", "2.5"),
    ("started('Pendulum', continuous=True).step([2.5, 0.0])", V, "action", "shape-(1,)",
     "[2.5, 0.0]"),
    ("started('Pendulum', continuous=True).step([nan])", V, "action", "finite", "[nan]"),
    ("started('Pendulum', continuous=True).step(np.array([-inf]))", V, "action", "finite", "-inf"),
    ("started('Pendulum', continuous=True).step(['1'])", T, "action", "shape-(1,)", "['1']"),
    ("started('Pendulum', continuous=True).step([True])", T, "action", "shape-(1,)", "[True]"),
    ("CartPole(masscart=1e308, masspole=1e308)", V, "total_mass", "finite", "masscart=1e+308"),
    ("CartPole(masspole=1e-200, length=1e-200)", V, "polemass_length", "non-zero", "1e-200"),
    ("Pendulum(gravity=1e300, length=1e-10)", V, "gravity_coefficient", "finite", "1e+300"),
    ("Pendulum(mass=1e-10, length=1e-150)", V, "torque_coefficient", "finite", "mass=1e-10"),
    ("Pendulum(length=1e200)", V, "torque_coefficient", "finite", "length=1e+200"),
]
NAMES = {"Pendulum": Pendulum, "CartPole": CartPole, "make": make, "np": np, "nan": math.nan,
         "inf": math.inf, "expert_params": expert_params, "started": started,
         "Discrete": envs.Discrete, "Box": envs.Box}


def says(message, term):
    """True if ``term`` occurs in ``message`` as a whole word."""
    return re.search(rf"(?<!\w){re.escape(term)}(?!\w)", message) is not None


@pytest.mark.parametrize("call, error, argument, expected, given", BAD, ids=[r[0] for r in BAD])
def test_bad_input_raises_naming_the_argument_what_it_expects_and_the_value_given(
        call, error, argument, expected, given):
    with pytest.raises(error) as raised:
        eval(call, dict(NAMES))
    message = str(raised.value)
    assert says(message, argument) and says(message, expected) and given in message, message
    if error is T and argument not in ("np_random", "action"):   # and the type given
        assert says(message, type(eval(given, dict(NAMES))).__name__), message


def test_an_unknown_keyword_is_refused_naming_it_and_the_accepted_ones():
    gym = sys.modules.get("gymnasium")   # imported by envs, where installed
    builds = [lambda: make("CartPole", mass=1.0), lambda: make("Pendulum", g=9.81)]
    if gym is not None:   # gymnasium.make passes its keywords to the same check
        builds += [lambda: gym.make("smmotil/CartPole-v1", mass=1.0),
                   lambda: gym.make("envs:smmotil/Pendulum-v1", g=9.81)]
    for build in builds:
        with pytest.raises(TypeError) as raised:
            build()
        message = str(raised.value)
        assert says(message, "'mass'") or says(message, "'g'"), message
        assert "'length'" in message and "'gravity'" in message, message


def test_a_step_that_would_give_a_non_finite_state_raises_naming_the_parameters():
    env = started("CartPole", length=1e-300)         # each step multiplies θ̇ by ~1e300
    with pytest.raises(FloatingPointError, match=r"length=1e-300.*non-finite"):
        for _ in range(3):
            env.step(1)
    state = env.state
    assert all(map(math.isfinite, state)) and env.elapsed_steps in (1, 2)   # left as it was


@pytest.mark.parametrize("name, arg", PHYSICAL + [
    ("Pendulum", "torques"), ("Pendulum", "version"), ("CartPole", "max_steps")])
def test_parameters_are_read_only(name, arg):
    env = make(name)
    before = repr(env), getattr(env, arg)
    with pytest.raises(AttributeError, match=arg):
        setattr(env, arg, 2.0)
    assert (repr(env), getattr(env, arg)) == before
    assert name == "Pendulum" or env.polemass_length == 0.05
