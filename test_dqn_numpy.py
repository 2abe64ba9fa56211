"""Tests of dqn_numpy.py: gradients, Adam, replay, the Bellman target, determinism, learning."""


import dataclasses
from pathlib import Path

import numpy as np
import pytest

import dqn_numpy as dq
import envs

# =========================================================================================
# 3. dqn_numpy.py
# =========================================================================================
def _dqn_rel_err(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(a) + np.linalg.norm(b), 1e-300)


def _dqn_fd_grad(f, params, h=1e-6):
    """Central finite differences of the scalar f() w.r.t. the array ``params`` (in place)."""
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


def _dqn_filled_agent(config, n=300, seed=0, reward_scale=1.0):
    """An agent (d = 4, A = 3) whose replay holds n random transitions, 20% terminal."""
    agent = dq.DQNAgent(4, 3, config)
    rng = np.random.default_rng(seed)
    agent.buffer.add(rng.normal(size=(n, 4)), rng.integers(0, 3, n),
                     reward_scale * rng.normal(size=n), rng.normal(size=(n, 4)),
                     rng.random(n) < 0.2)
    return agent


def _dqn_reference_td_errors(agent, batch):
    """δ_i = Q(s_i, a_i) − y_i transition by transition, the target written out here."""
    cfg, out = agent.config, []
    for s, a, r, s2, term in zip(*(batch[k] for k in ("obs", "action", "reward", "next_obs",
                                                       "terminated"))):
        q_next = agent.target.forward(s2[None])[0]
        a_star = np.argmax(agent.online.forward(s2[None])[0] if cfg.double_dqn else q_next)
        y = r if term else r + cfg.gamma * q_next[a_star]
        out.append(agent.online.forward(s[None])[0][a] - y)
    return np.array(out)


class _dqn_CounterEnv:
    """Deterministic env: obs (t, last action), reward 10 t + a at step t (1-based); the
    episode ends after ``length`` steps, terminated or truncated."""

    obs_dim, n_actions = 2, 3

    def __init__(self, length=5, terminate=True, reset_shape=(2,), step_shape=(2,)):
        self.length, self.terminate, self.t = length, terminate, 0
        self.reset_shape, self.step_shape = reset_shape, step_shape

    def reset(self, seed=None):
        self.t = 0
        return np.array([0.0, -1.0], np.float32).reshape(self.reset_shape), {}

    def step(self, action):
        self.t += 1
        end = self.t >= self.length
        obs = np.array([self.t, action], np.float32).reshape(self.step_shape)   # as Gymnasium
        return obs, 10.0 * self.t + action, end and self.terminate, end and not self.terminate, {}


def _dqn_counter_run(length=5, terminate=True, episodes=4, reward_fn=None, **cfg):
    cfg = dq.DQNConfig(**{"seed": 0, "learning_starts": 10**6, "eval_every": 0, **cfg})
    return dq.train(_dqn_CounterEnv(length, terminate), cfg, episodes, reward_fn=reward_fn)


@pytest.mark.parametrize("sizes,batch", [((3, 5, 2), 4), ((4, 64, 64, 2), 32),
                                         ((2, 7, 3, 5, 1), 6), ((6, 1), 3)])
def test_mlp_gradient_matches_finite_differences(sizes, batch):
    rng = np.random.default_rng(1)
    net = dq.MLP(sizes, rng)
    x = rng.normal(size=(batch, sizes[0]))
    w = rng.normal(size=(batch, sizes[-1]))          # L = Σ w ⊙ y, so dL/dy = w
    net.forward(x)
    g = net.backward(w).copy()
    fd = _dqn_fd_grad(lambda: float(np.sum(w * net.forward(x))), net.params)
    assert _dqn_rel_err(g, fd) < 1e-6


def test_mlp_forward_is_relu_of_affine_layers_with_linear_output():
    net = dq.MLP((3, 4, 2), np.random.default_rng(0))
    x = np.random.default_rng(1).normal(size=(5, 3))
    h = np.maximum(x @ net.W[0] + net.b[0], 0.0)                  # W[l] is W_lᵀ (n_{l−1}, n_l)
    np.testing.assert_allclose(net.forward(x), h @ net.W[1] + net.b[1], rtol=1e-14)
    bound = 1 / np.sqrt(3)
    assert np.abs(net.W[0]).max() <= bound and np.abs(net.W[0]).max() > 0.7 * bound
    b = dq.MLP((4, 200), np.random.default_rng(0)).b[0]     # biases U(−1/2, 1/2) as W
    assert -0.5 <= b.min() < -0.45 and 0.45 < b.max() <= 0.5


@pytest.mark.parametrize("loss,kappa", [("huber", 1.0), ("huber", 2.5), ("mse", 1.0)])
def test_td_loss_gradient_matches_finite_differences(loss, kappa):
    cfg = dq.DQNConfig(hidden=(16, 16), batch_size=32, loss=loss, huber_delta=kappa,
                       dtype="float64")
    agent = _dqn_filled_agent(cfg, reward_scale=6.0)     # |δ| on both sides of κ
    agent.target.params[:] += 0.1 * np.random.default_rng(2).normal(size=agent.target.params.size)
    batch = agent.buffer.sample(32)
    delta = _dqn_reference_td_errors(agent, batch)
    assert 3 <= np.sum(np.abs(delta) > kappa) <= 29
    _, g = agent.loss_and_grad(batch)
    g = g.copy()
    fd = _dqn_fd_grad(lambda: agent.loss_and_grad(batch)[0], agent.online.params)
    assert _dqn_rel_err(g, fd) < 1e-6


@pytest.mark.parametrize("loss,kappa,double", [("huber", 1.0, True), ("huber", 2.5, True),
                                               ("huber", 1.0, False), ("mse", 1.0, True)])
def test_td_loss_is_mean_huber_of_the_bellman_td_error(loss, kappa, double):
    cfg = dq.DQNConfig(hidden=(8,), batch_size=64, loss=loss, huber_delta=kappa,
                       double_dqn=double, gamma=0.9, dtype="float64")
    agent = _dqn_filled_agent(cfg, reward_scale=6.0)
    agent.target.params[:] = np.random.default_rng(4).normal(size=agent.target.params.size)
    batch = agent.buffer.sample(64)
    s2 = batch["next_obs"]
    # the online and the target networks disagree on a* for some s': double DQN matters
    assert np.sum(agent.online.forward(s2).argmax(1) != agent.target.forward(s2).argmax(1)) > 5
    assert 5 < batch["terminated"].sum() < 59
    d = _dqn_reference_td_errors(agent, batch)
    if loss == "huber":
        assert 5 < np.sum(np.abs(d) > kappa) < 59
        rho = np.where(np.abs(d) <= kappa, 0.5 * d**2, kappa * (np.abs(d) - 0.5 * kappa))
    else:
        rho = 0.5 * d**2
    loss_value, _ = agent.loss_and_grad(batch)
    assert loss_value == pytest.approx(rho.mean(), rel=1e-12)


def test_adam_two_steps_match_hand_arithmetic():
    p0 = np.array([1.0, -2.0, 0.5])
    g1, g2 = np.array([0.3, -4.0, 1e-9]), np.array([-1.0, 2.0, 0.5])
    p = p0.copy()
    opt = dq.Adam(p, lr=0.01, beta1=0.8, beta2=0.99, eps=1e-3)
    opt.step(g1)
    m1, v1 = 0.2 * g1, 0.01 * g1**2
    p1 = p0 - 0.01 * (m1 / 0.2) / (np.sqrt(v1 / 0.01) + 1e-3)
    np.testing.assert_allclose(p, p1, rtol=1e-13)
    opt.step(g2)
    m2, v2 = 0.8 * m1 + 0.2 * g2, 0.99 * v1 + 0.01 * g2**2
    p2 = p1 - 0.01 * (m2 / (1 - 0.8**2)) / (np.sqrt(v2 / (1 - 0.99**2)) + 1e-3)
    np.testing.assert_allclose(p, p2, rtol=1e-13)
    np.testing.assert_allclose(opt.m, m2, rtol=1e-14)
    np.testing.assert_allclose(opt.v, v2, rtol=1e-14)


def test_adam_defaults_are_kingma_and_ba():
    p, g = np.array([1.0, 2.0]), np.array([3.0, -1e-8])
    dq.Adam(p).step(g)                                 # first step: m̂ = g, v̂ = g²
    np.testing.assert_allclose(p, [1.0, 2.0] - 1e-3 * g / (np.abs(g) + 1e-8), rtol=1e-15)


def test_adam_minimises_an_ill_conditioned_quadratic():
    c = np.array([3.0, -1.0, 0.5, 10.0])
    scale = np.array([1.0, 10.0, 0.1, 100.0])
    p = np.zeros(4)
    opt = dq.Adam(p, lr=0.05)
    for _ in range(3000):
        opt.step(scale * (p - c))                      # ∇ ½ Σ scale (p − c)²
    assert np.max(np.abs(p - c)) < 1e-3


def test_subnormal_flush_zeroes_only_tiny_moments_every_flush_every_steps():
    p = np.zeros(4)
    opt = dq.Adam(p, lr=1e-3, beta1=0.5, beta2=0.5, flush_every=2)   # threshold 1e-30
    opt.m[:] = [5e-320, -1e-31, 1e-20, 4e-30]
    opt.v[:] = [5e-320, 1e-31, 1e-20, 4e-30]
    opt.step(np.zeros(4))
    assert opt.m[0] > 0 and opt.m[1] < 0                # step 1: no flush yet
    opt.step(np.zeros(4))
    assert opt.m.tolist() == [0.0, 0.0, 0.25e-20, 1e-30] == opt.v.tolist()   # 1e-30 stays


def test_unflushed_moment_of_a_dead_unit_sticks_in_the_subnormals():
    p = np.zeros(1)
    opt = dq.Adam(p, lr=1e-3)                          # default: no flush
    opt.step(np.ones(1))
    for _ in range(8000):                              # gradient exactly 0 afterwards
        opt.step(np.zeros(1))
    stuck = opt.m[0]
    assert 0.0 < stuck < np.finfo(float).tiny          # subnormal, not 0
    for _ in range(1000):
        opt.step(np.zeros(1))
    assert opt.m[0] == stuck                           # β1 · m rounds back to m: it never leaves


def test_replay_wraps_around_and_keeps_the_newest():
    buf = dq.ReplayBuffer(5, 2, np.random.default_rng(0))
    for start in (0, 3, 6):                            # 9 transitions into 5 slots
        r = np.arange(start, start + 3, dtype=float)
        buf.add(np.c_[r, r], np.ones(3, int), r, np.c_[r, -r], r > 6)
    assert buf.size == 5 and buf.pos == 4
    stored = buf.stored()
    assert stored["reward"].tolist() == [5.0, 6.0, 7.0, 8.0, 4.0]   # slot 3 got transition 8
    np.testing.assert_array_equal(stored["next_obs"][:, 1], -stored["reward"])
    np.testing.assert_array_equal(stored["obs"][:, 0], stored["reward"])
    assert stored["terminated"].tolist() == [False, False, True, True, False]
    assert stored["action"].tolist() == [1] * 5


def test_replay_add_of_more_than_capacity_keeps_the_last_capacity():
    buf = dq.ReplayBuffer(3, 1, np.random.default_rng(0))
    buf.add(np.zeros((1, 1)), [0], [-1.0], np.zeros((1, 1)), [False])
    r = np.arange(7.0)
    buf.add(r[:, None], np.zeros(7, int), r, r[:, None], np.zeros(7, bool))
    assert buf.size == 3 and buf.pos == 2
    assert buf.stored()["reward"].tolist() == [5.0, 6.0, 4.0]        # pos = 2 holds the oldest


def test_replay_samples_only_filled_slots_uniformly():
    buf = dq.ReplayBuffer(100, 1, np.random.default_rng(0))
    r = np.arange(7, dtype=float) + 1.0
    buf.add(r[:, None], np.ones(7, int), r, r[:, None], np.zeros(7, bool))
    batch = buf.sample(7000)
    counts = np.bincount(batch["reward"].astype(int), minlength=8)
    assert counts[0] == 0                              # never an empty (zero) slot
    assert counts[1:].min() > 850 and counts[1:].max() < 1150   # 1000 ± 4.8σ
    assert np.all(batch["action"] == 1)
    np.testing.assert_array_equal(batch["obs"][:, 0], batch["reward"])


def test_termination_stops_the_bootstrap_and_truncation_does_not():
    cfg = dq.DQNConfig(hidden=(8,), gamma=0.5, loss="mse", double_dqn=False, dtype="float64")
    agent = dq.DQNAgent(2, 2, cfg)
    s2 = np.array([[1.0, -2.0], [1.0, -2.0]])
    batch = {"obs": np.zeros((2, 2)), "action": np.array([0, 0]), "reward": np.array([1.0, 1.0]),
             "next_obs": s2, "terminated": np.array([True, False])}   # terminal, truncated
    q0 = agent.online.forward(np.zeros((1, 2)))[0, 0]
    bootstrap = 0.5 * agent.target.forward(s2[:1])[0].max()          # γ max_a Q⁻(s', a)
    assert abs(bootstrap) > 1e-2
    expected = 0.5 * ((q0 - 1.0) ** 2 + (q0 - 1.0 - bootstrap) ** 2) / 2
    assert agent.loss_and_grad(batch)[0] == pytest.approx(expected, rel=1e-12)


def test_train_stores_termination_only_at_a_terminal_end():
    _, agent = _dqn_counter_run(length=5, terminate=True, episodes=3)
    assert agent.buffer.stored()["terminated"].tolist() == [False] * 4 + [True] + \
        [False] * 4 + [True] + [False] * 4 + [True]
    _, agent = _dqn_counter_run(length=5, terminate=False, episodes=3)   # env truncates
    assert agent.buffer.size == 15 and not agent.buffer.stored()["terminated"].any()
    hist, agent = _dqn_counter_run(length=50, terminate=True, episodes=2, max_steps=7)
    assert hist["length"].tolist() == [7, 7] and not agent.buffer.stored()["terminated"].any()
    hist, _ = dq.train(_dqn_CounterEnv(length=500), dq.DQNConfig(eval_every=1, eval_episodes=1), 1)
    assert hist["length"].tolist() == [200]            # the default cap, not the env's 500
    assert 10 * 200 * 201 / 2 <= hist["eval_return"][0] <= 10 * 200 * 201 / 2 + 2 * 200


def test_train_advances_the_observation_and_stores_transitions_in_time_order():
    hist, agent = _dqn_counter_run(length=4, episodes=3, reward_scale=0.5)
    st = agent.buffer.stored()
    t = np.tile(np.arange(4.0), 3)
    np.testing.assert_array_equal(st["obs"][:, 0], t)                 # s_t has time t
    np.testing.assert_array_equal(st["obs"][::4, 1], [-1.0] * 3)      # s_0 from reset
    np.testing.assert_array_equal(st["next_obs"][:, 0], t + 1)        # s_{t+1}
    np.testing.assert_array_equal(st["next_obs"][:, 1], st["action"])  # a_t led to s_{t+1}
    np.testing.assert_array_equal(st["obs"][1:4, 1], st["action"][:3])
    np.testing.assert_array_equal(st["reward"], 0.5 * (10.0 * (t + 1) + st["action"]))
    np.testing.assert_array_equal(hist["return"], [100.0 + st["action"][4 * e:4 * e + 4].sum()
                                                   for e in range(3)])  # unscaled


def test_reward_fn_rewards_are_what_reach_replay_in_time_order():
    seen = []

    def reward_fn(next_obs, rng):
        seen.append(next_obs.copy())
        return 0.25 + next_obs[:, 0] ** 2              # increasing in time: order is visible

    hist, agent = _dqn_counter_run(length=6, episodes=3, reward_fn=reward_fn, reward_scale=2.0)
    st = agent.buffer.stored()
    assert [len(s) for s in seen] == [6, 6, 6]
    np.testing.assert_array_equal(np.concatenate(seen), st["next_obs"])
    np.testing.assert_array_equal(st["reward"], 2.0 * (0.25 + st["next_obs"][:, 0] ** 2))
    np.testing.assert_array_equal(hist["imitation_return"], [0.25 * 6 + 91.0] * 3)
    assert np.all(hist["return"] >= 210.0)             # the true return, never reward_fn's


def test_imitation_score_not_true_return_selects_the_best_checkpoint():
    hist, _ = _dqn_counter_run(length=5, episodes=4, eval_every=2, eval_episodes=2,
                               reward_fn=lambda s, rng: np.full(len(s), 3.0))
    assert hist["eval_score"].tolist() == [15.0, 15.0]
    assert np.all(hist["eval_return"] >= 150.0)
    assert hist["best_episode"] == 4                   # ties: the later checkpoint


def _noisy_reward(s, rng):
    """A reward that draws from its rng, as SMMOTIL's directions do."""
    return -np.abs(s[:, 0]) + 0.01 * rng.standard_normal(len(s))


def test_training_rewards_do_not_depend_on_the_evaluation_schedule():
    runs = {}
    for every in (10, 0):
        cfg = dq.DQNConfig(seed=2, learning_starts=40, batch_size=16, max_steps=20,
                           eval_every=every, eval_episodes=2, keep_best=False)
        runs[every] = dq.train(envs.Pendulum(), cfg, 25, reward_fn=_noisy_reward)
    (h10, a10), (h0, a0) = runs[10], runs[0]
    assert len(h10["eval_episode"]) == 3 and len(h0["eval_episode"]) == 0
    for key in ("imitation_return", "return", "loss"):
        np.testing.assert_array_equal(h10[key], h0[key], err_msg=key)
    np.testing.assert_array_equal(a10.online.params, a0.online.params)
    assert np.isfinite(h10["loss"][-1])                # learning was on


def test_reward_fn_draws_from_the_reward_stream_and_scores_from_a_reseeded_other():
    calls = []

    def reward_fn(s, rng):
        calls.append((len(s), rng))
        return _noisy_reward(s, rng)

    cfg = dq.DQNConfig(seed=3, learning_starts=10**6, eval_every=2, eval_episodes=2, max_steps=9)
    hist, agent = dq.train(envs.Pendulum(), cfg, 6, reward_fn=reward_fn)
    assert len(calls) == 6 + 3 * 2                     # every 2 episodes: 2 train, 2 eval calls
    train_rngs = [rng for i, (_, rng) in enumerate(calls) if i % 4 < 2]
    eval_rngs = [rng for i, (_, rng) in enumerate(calls) if i % 4 >= 2]
    assert all(rng is agent.rngs["reward"] for rng in train_rngs)
    assert all(isinstance(rng, np.random.Generator) and rng is not agent.rngs["reward"]
               for rng in eval_rngs)
    # the same weights, start states and reward draws at every evaluation: equal scores
    assert len(set(hist["eval_score"].tolist())) == 1
    assert hist["imitation_return"][0] != hist["imitation_return"][1]   # fresh noise in training
    again, _ = dq.train(envs.Pendulum(), cfg, 6, reward_fn=_noisy_reward)
    np.testing.assert_array_equal(hist["imitation_return"], again["imitation_return"])
    other, _ = dq.train(envs.Pendulum(), dataclasses.replace(cfg, seed=4), 6, reward_fn=_noisy_reward)
    assert not np.array_equal(hist["eval_score"], other["eval_score"])


def test_agent_streams_are_spawned_once_from_the_seed():
    a, b = dq.DQNAgent(3, 5, dq.DQNConfig(seed=7)), dq.DQNAgent(3, 5, dq.DQNConfig(seed=7))
    assert list(a.rngs) == ["init", "explore", "replay", "env_reset", "eval", "reward",
                            "eval_reward"]
    first = [rng.integers(2**62) for rng in a.rngs.values()]
    assert len(set(first)) == len(first)               # independent streams
    assert first == [rng.integers(2**62) for rng in b.rngs.values()]
    assert a.explore_rng is a.rngs["explore"] and a.buffer.rng is a.rngs["replay"]


def test_updates_start_after_learning_starts_and_follow_train_every():
    _, agent = _dqn_counter_run(length=9, episodes=6, learning_starts=20, batch_size=8,
                                train_every=4)
    # replay holds 9 e transitions during episode e; updates at global steps 28..54 ≡ 0 mod 4
    assert agent.n_updates == len([s for s in range(28, 55) if s % 4 == 0]) == 7
    assert np.isfinite(agent.online.params).all()      # keep_best without evaluations: kept
    _, agent = _dqn_counter_run(length=10, episodes=3, learning_starts=0, batch_size=12)
    assert agent.n_updates == 10                       # batch_size still gates: from episode 3
    _, agent = _dqn_counter_run(length=9, episodes=3, learning_starts=18, batch_size=8)
    assert agent.n_updates == 9                        # exactly learning_starts stored: updates


def test_target_network_syncs_every_target_update_every_updates():
    agent = _dqn_filled_agent(dq.DQNConfig(target_update_every=3))
    start = agent.target.params.copy()
    synced = []
    for _ in range(7):
        agent.update()
        synced.append(np.array_equal(agent.target.params, agent.online.params))
    assert synced == [False, False, True, False, False, True, False]
    assert not np.array_equal(agent.target.params, start)


def test_epsilon_decays_linearly_then_holds_eps_end():
    cfg = dq.DQNConfig(eps_start=0.9, eps_end=0.3, eps_decay_episodes=4)
    assert [dq.epsilon_at(e, cfg) for e in range(7)] == pytest.approx(
        [0.9, 0.75, 0.6, 0.45, 0.3, 0.3, 0.3], abs=1e-15)
    assert dq.epsilon_at(4, cfg) == 0.3 and dq.epsilon_at(1000, cfg) == 0.3
    hist, _ = _dqn_counter_run(episodes=6, eps_start=0.9, eps_end=0.3, eps_decay_episodes=4)
    assert hist["epsilon"].tolist() == [dq.epsilon_at(e, cfg) for e in range(6)]
    assert dq.epsilon_at(3, dq.DQNConfig(eps_decay_episodes=0)) == 0.01


def test_act_explores_with_probability_epsilon():
    agent = dq.DQNAgent(4, 3, dq.DQNConfig(seed=1))
    obs = np.array([0.1, -0.2, 0.3, 0.0])
    greedy = agent.greedy_action(obs)
    acts = np.array([agent.act(obs, 0.6) for _ in range(6000)])
    # a non-greedy action has probability 0.6 · 2/3 = 0.4
    assert abs(np.mean(acts != greedy) - 0.4) < 0.03
    assert set(acts.tolist()) == {0, 1, 2}
    assert all(agent.act(obs, 0.0) == greedy for _ in range(100))


def test_rollout_returns_next_states_and_the_return_and_honours_max_steps():
    states, total = dq.rollout(_dqn_CounterEnv(length=5), lambda obs: 2, seed=0)
    np.testing.assert_array_equal(states, [[t, 2.0] for t in range(1, 6)])
    assert states.dtype == np.float64                  # from the env's float32
    assert total == 10.0 * 15 + 2 * 5
    states, total = dq.rollout(_dqn_CounterEnv(length=50), lambda obs: 0, seed=0, max_steps=3)
    assert len(states) == 3 and total == 60.0
    assert dq.rollout(_dqn_CounterEnv(length=50), lambda obs: 0, seed=0, max_steps=1)[1] == 10.0
    returns = dq.evaluate(dq.DQNAgent(2, 3, dq.DQNConfig(max_steps=4)), _dqn_CounterEnv(50), 3, 0)
    assert returns.shape == (3,) and np.all((returns >= 100.0) & (returns <= 108.0))


def test_rollout_and_evaluate_start_from_the_seeded_reset():
    env = envs.Pendulum()
    env.reset(seed=5)
    first = env.step(4)[0]
    states, _ = dq.rollout(envs.Pendulum(), lambda obs: 4, seed=5, max_steps=3)
    np.testing.assert_array_equal(states[0], first)
    agent = dq.DQNAgent(3, 5, dq.DQNConfig(max_steps=20))
    r7 = dq.evaluate(agent, envs.Pendulum(), 3, seed=7)
    assert r7.tolist() == dq.evaluate(agent, envs.Pendulum(), 3, seed=7).tolist()
    assert len(set(r7.tolist())) == 3 and not np.array_equal(r7, dq.evaluate(agent, env, 3, 8))


def test_evaluations_use_eval_env_its_fixed_start_states_and_max_steps():
    cfg = dq.DQNConfig(learning_starts=10**6, eval_every=1, eval_episodes=2, max_steps=7)
    hist, _ = dq.train(_dqn_CounterEnv(length=4), cfg, 3, eval_env=_dqn_CounterEnv(length=50))
    assert np.all((hist["eval_return"] >= 280) & (hist["eval_return"] <= 294))   # 7 steps
    cfg = dq.DQNConfig(learning_starts=10**6, eval_every=1, eval_episodes=2, max_steps=30)
    hist, _ = dq.train(envs.Pendulum(), cfg, 3)
    assert len(set(hist["eval_return"].tolist())) == 1  # same weights, same start states


def test_train_defaults_to_dqnconfig_and_300_episodes():
    hist, agent = dq.train(_dqn_CounterEnv(length=1))
    assert hist["return"].shape == (300,) and agent.config == dq.DQNConfig()


def test_boundary_configs_are_accepted():
    assert dq.DQNConfig(eps_start=0.5, eps_end=0.5).eps_end == 0.5
    assert dq.DQNConfig(buffer_size=32, batch_size=32).batch_size == 32
    edges = dict(gamma=0.0, eps_start=0.0, eps_end=0.0, adam_beta1=0.0, adam_beta2=0.0,
                 hidden=(1,), seed=0, eval_every=0, learning_starts=0, eps_decay_episodes=0)
    assert dataclasses.asdict(dq.DQNConfig(**edges)).items() >= edges.items()
    assert dq.DQNConfig(gamma=1.0, eps_start=1.0, eps_end=1.0).gamma == 1.0
    assert dq.DQNAgent(4, 1).greedy_action(np.zeros(4)) == 0
    assert dq.DQNAgent(1, 2).greedy_action(np.zeros(1)) in (0, 1)


def test_agent_hands_the_config_to_adam():
    cfg = dq.DQNConfig(lr=0.25, adam_beta1=0.5, adam_beta2=0.75, adam_eps=0.125)
    optim = dq.DQNAgent(2, 2, cfg).optim
    assert (optim.lr, optim.beta1, optim.beta2, optim.eps) == (0.25, 0.5, 0.75, 0.125)


def test_load_refuses_an_archive_with_pickled_objects(tmp_path):
    agent = dq.DQNAgent(2, 3, dq.DQNConfig(hidden=(4,)))
    path = agent.save(tmp_path / "agent")
    with np.load(path) as z:
        arrays = dict(z)
    np.savez(path, **{**arrays, "obs_dim": np.array([2], dtype=object)})   # needs a pickle
    with pytest.raises(ValueError, match="allow_pickle"):
        dq.DQNAgent.load(path)


def test_agent_flushes_adam_moments_every_flush_every_updates():
    agent = _dqn_filled_agent(dq.DQNConfig(flush_every=2, flush_threshold=1.0))
    agent.update()
    assert np.count_nonzero(agent.optim.m) > 1000
    agent.update()
    assert not agent.optim.m.any() and not agent.optim.v.any()


def test_keep_best_returns_the_weights_of_the_best_evaluation():
    import dataclasses
    cfg = dq.DQNConfig(seed=4, learning_starts=100, eval_every=3, eval_episodes=3)
    hist, agent = dq.train(envs.CartPole(), cfg, episodes=15)
    scores = hist["eval_score"]
    best = hist["eval_episode"][len(scores) - 1 - np.argmax(scores[::-1])]   # last of the max
    assert hist["best_episode"] == best < 15 and len(set(scores.tolist())) > 1
    np.testing.assert_array_equal(hist["eval_score"], hist["eval_return"])
    _, at_best = dq.train(envs.CartPole(), dataclasses.replace(cfg, keep_best=False), int(best))
    np.testing.assert_array_equal(agent.online.params, at_best.online.params)
    np.testing.assert_array_equal(agent.target.params, agent.online.params)
    h_last, last = dq.train(envs.CartPole(), dataclasses.replace(cfg, keep_best=False), 15)
    assert h_last["best_episode"] == 15
    assert not np.array_equal(last.online.params, at_best.online.params)


def _random_policy_return(env, seed, episodes=10):
    """Mean return of uniformly random actions over ``episodes`` seeded episodes."""
    rng = np.random.default_rng(seed)
    return np.mean([dq.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                               int(rng.integers(2**31 - 1)), 200)[1] for _ in range(episodes)])


@pytest.mark.slow
def test_short_cartpole_run_improves_return():
    hist, agent = dq.train(envs.CartPole(), dq.DQNConfig(seed=0), episodes=100)
    assert hist["return"][:10].mean() < 40
    assert dq.evaluate(agent, envs.CartPole(), 10, seed=123).mean() >= 120


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_short_pendulum_run_beats_the_untrained_and_the_random_policy(seed):
    cfg = dq.DQNConfig(seed=seed)
    untrained = dq.evaluate(dq.DQNAgent(3, 5, cfg), envs.Pendulum(), 10, seed=100 + seed).mean()
    _, agent = dq.train(envs.Pendulum(), cfg, episodes=40)
    trained = dq.evaluate(agent, envs.Pendulum(), 10, seed=100 + seed).mean()
    random = _random_policy_return(envs.Pendulum(), seed=100 + seed)
    # measured (seeds 0-2): trained -101 to -176, untrained -1469 to -1553, random about -1185
    assert trained > max(untrained, random) + 600


def _expert_states(setting):
    """The five committed demonstrations of ``setting``, (T_p, d) arrays in Table 1's order."""
    with np.load(Path(__file__).resolve().parent / "data" / f"experts_{setting}.npz") as z:
        return [z[f"states_{p}"] for p in range(5)]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_an_imitating_agent_beats_the_random_policy_in_true_return(method):
    import smmotil

    demos = _expert_states("pendulum-length")          # the agent: l = m = 1, as the experts v0
    for seed in (0, 1):
        reward_fn = smmotil.imitation_reward_fn(method, demos, seed)
        cfg = dq.DQNConfig(seed=seed, keep_best=False, eval_every=0)   # as the experiment
        hist, agent = dq.train(envs.Pendulum(version="v0"), cfg, 50, reward_fn=reward_fn)
        assert np.isfinite(hist["imitation_return"]).all()
        trained = dq.evaluate(agent, envs.Pendulum(version="v0"), 10, seed=100 + seed).mean()
        random = _random_policy_return(envs.Pendulum(version="v0"), seed=100 + seed)
        # measured: trained -98 to -191 (both methods, seeds 0-1), random about -1185
        assert trained > random + 600, (seed, trained, random)


@pytest.mark.slow
def test_the_dqn_meets_its_quality_bars_on_8_of_10_seeds():
    import benchmarks

    for result in benchmarks.quality_bars(workers=2):
        assert result["met"] and len(result["per_seed"]) == 10, result


def test_same_seed_gives_bitwise_identical_training():
    cfg = dq.DQNConfig(seed=3, learning_starts=100, eval_every=5)
    h1, a1 = dq.train(envs.CartPole(), cfg, episodes=25)
    h2, a2 = dq.train(envs.CartPole(), cfg, episodes=25)
    for key in h1:
        assert np.array_equal(h1[key], h2[key], equal_nan=True), key
    assert np.array_equal(a1.online.params, a2.online.params)
    assert not np.isnan(h1["loss"][-1])
    h3, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=4, learning_starts=100, eval_every=5),
                     episodes=25)
    assert not np.array_equal(h1["return"], h3["return"])


def test_save_load_gives_the_same_agent(tmp_path):
    agent = _dqn_filled_agent(dq.DQNConfig(seed=5, hidden=(16, 8), target_update_every=7))
    for _ in range(20):
        agent.update()
    agent.save(tmp_path / "agent.npz")
    loaded = dq.DQNAgent.load(tmp_path / "agent.npz")
    obs = np.random.default_rng(0).normal(size=(200, 4)) * 2
    a1 = [agent.greedy_action(o) for o in obs]
    assert a1 == [loaded.greedy_action(o) for o in obs] and len(set(a1)) > 1
    assert np.array_equal(agent.online.params, loaded.online.params)
    assert np.array_equal(agent.target.params, loaded.target.params)
    assert not np.array_equal(agent.target.params, agent.online.params)
    assert loaded.config == agent.config and loaded.buffer.size == 0


def test_any_accepted_config_saves_and_loads_with_python_numbers(tmp_path):
    cfg = dq.DQNConfig(seed=np.int64(3), lr=np.float32(0.5), hidden=(np.int32(8),),
                       gamma=np.float64(0.9))
    assert cfg == dq.DQNConfig(seed=3, lr=float(np.float32(0.5)), hidden=(8,), gamma=0.9)
    assert type(cfg.seed) is int and type(cfg.lr) is float and type(cfg.hidden[0]) is int
    assert type(cfg.gamma) is float and type(cfg.eps_end) is float
    agent = dq.DQNAgent(np.int64(2), np.int16(3), cfg)
    assert type(agent.obs_dim) is int and type(agent.n_actions) is int
    agent.save(tmp_path / "a.npz")
    assert dq.DQNAgent.load(tmp_path / "a.npz").config == cfg


def test_save_and_load_take_the_same_path_with_the_npz_suffix_rule(tmp_path):
    agent = dq.DQNAgent(2, 3, dq.DQNConfig(seed=1, hidden=(4,)))
    assert agent.save(str(tmp_path / "x")) == tmp_path / "x.npz"
    assert agent.save(tmp_path / "y.npz") == tmp_path / "y.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.npz", "y.npz"]
    for path in (str(tmp_path / "x"), tmp_path / "x.npz", tmp_path / "y"):
        np.testing.assert_array_equal(dq.DQNAgent.load(path).online.params, agent.online.params)


@pytest.mark.filterwarnings("error")                   # no mean of an empty list of losses
def test_history_has_the_contract_keys_and_lengths():
    hist, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=1, eval_every=3), episodes=5)
    for key in ("return", "imitation_return", "length", "loss", "epsilon"):
        assert hist[key].shape == (5,), key
    assert sorted(hist) == sorted(["return", "imitation_return", "length", "loss", "epsilon",
                                   "eval_episode", "eval_return", "eval_score", "best_episode"])
    assert np.isnan(hist["imitation_return"]).all() and np.isnan(hist["loss"]).all()
    assert hist["eval_episode"].tolist() == [3, 5]
    assert hist["length"].dtype == hist["eval_episode"].dtype == np.int64
    assert hist["epsilon"][0] == 1.0 and np.all(np.diff(hist["epsilon"]) < 0)


class _dqn_BoxOnly:
    """A Gymnasium-like env with a 1-D observation space and no discrete action space."""

    observation_space = type("Box", (), {"shape": (6,)})()


class _dqn_Spaces(_dqn_BoxOnly):
    action_space = type("Discrete", (), {"n": 5})()
    obs_dim = 6                                        # alone, not our envs' pair of attributes


def test_env_dims_reads_our_envs_and_gymnasium_spaces():
    assert dq.env_dims(envs.Pendulum()) == (3, 5) and dq.env_dims(_dqn_Spaces()) == (6, 5)


def test_a_continuous_gymnasium_env_is_refused_for_its_box_of_actions():
    gym = pytest.importorskip("gymnasium", reason="Gymnasium is the test oracle env")
    with pytest.raises(TypeError, match=r"^env\b.*Discrete.*Box\(.*continuous.*envs\.Pendulum"):
        dq.train(gym.make("Pendulum-v1"))


def test_gymnasium_env_trains_through_the_same_code_path():
    gym = pytest.importorskip("gymnasium", reason="Gymnasium is the test oracle env")
    env = gym.make("CartPole-v1", max_episode_steps=200)
    assert not hasattr(env, "obs_dim")                 # read from the spaces
    hist, agent = dq.train(env, dq.DQNConfig(seed=0, learning_starts=50), episodes=10)
    assert agent.obs_dim == 4 and agent.n_actions == 2
    assert hist["length"].sum() == agent.buffer.size
    assert np.isfinite(hist["loss"][-1])


def test_float32_agent_computes_the_float64_loss_and_gradient_to_float32_precision():
    agents = {t: _dqn_filled_agent(dq.DQNConfig(dtype=t, hidden=(16,))) for t in ("float32", "float64")}
    for agent in agents.values():
        agent.target.params[:] = 0.05                  # Q⁻ ≠ Q
    batch = agents["float64"].buffer.sample(32)
    (l32, g32), (l64, g64) = (agents[t].loss_and_grad(batch) for t in ("float32", "float64"))
    assert agents["float32"].online.params.dtype == np.float32 == g32.dtype
    a32 = agents["float32"]
    assert a32.buffer.obs.dtype == a32.buffer.reward.dtype == a32.optim.m.dtype == np.float32
    assert a32.buffer.next_obs.dtype == np.float32
    assert a32.target.params.dtype == np.float32 and a32.buffer.terminated.dtype == bool
    assert agents["float32"].q_values(np.zeros(4)).dtype == np.float32
    assert abs(l32 - l64) < 1e-5 * abs(l64) and _dqn_rel_err(g32, g64) < 1e-5
    np.testing.assert_array_equal(agents["float32"].online.params,
                                  agents["float64"].online.params.astype(np.float32))


def test_diverged_weights_raise_floating_point_error():
    agent = dq.DQNAgent(4, 2)
    agent.online.params[:] = np.inf
    with pytest.raises(FloatingPointError, match="^Q-values are not finite"), \
            np.errstate(invalid="ignore"):  # inf − inf in the matmul is the point here
        agent.greedy_action(np.ones(4))


class _dqn_ContinuousActions(_dqn_BoxOnly):
    action_space = type("Box", (), {"shape": (1,), "low": -2.0, "high": 2.0})()


class _dqn_ImageObservations(_dqn_Spaces):
    observation_space = type("Box", (), {"shape": (8, 8)})()


_DQN_CFG = dq.DQNConfig
# (call, exception, the argument its message must name): one row per check
_DQN_BAD_INPUTS = [
    (lambda: _DQN_CFG(eps_start=0.0, eps_end=1.0), ValueError, "eps_end"),
    (lambda: _DQN_CFG(lr=0.0), ValueError, "lr"),
    (lambda: _DQN_CFG(lr=float("inf")), ValueError, "lr"),
    (lambda: _DQN_CFG(lr="0.1"), TypeError, "lr"),
    (lambda: _DQN_CFG(reward_scale=True), TypeError, "reward_scale"),
    (lambda: _DQN_CFG(gamma=1.5), ValueError, "gamma"),
    (lambda: _DQN_CFG(eps_start=1.5), ValueError, "eps_start"),
    (lambda: _DQN_CFG(eps_end=-0.5), ValueError, "eps_end"),
    (lambda: _DQN_CFG(adam_beta1=1.0), ValueError, "adam_beta1"),
    (lambda: _DQN_CFG(adam_beta2=1.0), ValueError, "adam_beta2"),
    (lambda: _DQN_CFG(buffer_size=0), ValueError, "buffer_size"),
    (lambda: _DQN_CFG(batch_size=0), ValueError, "batch_size"),
    (lambda: _DQN_CFG(max_steps=0), ValueError, "max_steps"),
    (lambda: _DQN_CFG(train_every=0), ValueError, "train_every"),
    (lambda: _DQN_CFG(target_update_every=0), ValueError, "target_update_every"),
    (lambda: _DQN_CFG(eval_episodes=0), ValueError, "eval_episodes"),
    (lambda: _DQN_CFG(seed=-1), ValueError, "seed"),
    (lambda: _DQN_CFG(batch_size=32.0), TypeError, "batch_size"),
    (lambda: _DQN_CFG(seed=True), TypeError, "seed"),
    (lambda: _DQN_CFG(hidden=(64, 0)), ValueError, "hidden"),
    (lambda: _DQN_CFG(hidden=(64.0,)), TypeError, "hidden"),
    (lambda: _DQN_CFG(hidden=[64]), TypeError, "hidden"),
    (lambda: _DQN_CFG(hidden=()), TypeError, "hidden"),
    (lambda: _DQN_CFG(loss="l1"), ValueError, "loss"),
    (lambda: _DQN_CFG(dtype="float16"), ValueError, "dtype"),
    (lambda: _DQN_CFG(double_dqn=1), TypeError, "double_dqn"),
    (lambda: _DQN_CFG(buffer_size=100, batch_size=200), ValueError, "batch_size"),
    (lambda: dq.DQNAgent(0, 2), ValueError, "obs_dim"),
    (lambda: dq.DQNAgent(4, 0), ValueError, "n_actions"),
    (lambda: dq.DQNAgent(4, 2, config={}), TypeError, "config"),
    (lambda: dq.DQNAgent(4, 2).greedy_action(np.zeros(3)), ValueError, "obs"),
    (lambda: dq.DQNAgent(4, 2).greedy_action([0.0, np.nan, 0.0, 0.0]), ValueError, "obs"),
    (lambda: dq.DQNAgent(4, 2).save(3), TypeError, "path"),
    (lambda: dq.DQNAgent.load(None), TypeError, "path"),
    (lambda: dq.ReplayBuffer(3, 1, np.random.default_rng(0)).sample(2), ValueError, "ReplayBuffer"),
    (lambda: dq.rollout(_dqn_CounterEnv(), lambda obs: 0, 0, max_steps=0), ValueError, "max_steps"),
    (lambda: dq.evaluate(dq.DQNAgent(2, 3), _dqn_CounterEnv(), 0, 0), ValueError, "episodes"),
    (lambda: dq.evaluate(dq.DQNAgent(2, 3), _dqn_CounterEnv(), 1, -1), ValueError, "seed"),
    (lambda: dq.env_dims(object()), TypeError, "env"),
    (lambda: dq.env_dims(_dqn_ImageObservations()), TypeError, "env"),
    (lambda: dq.env_dims(_dqn_BoxOnly()), TypeError, "env"),
    (lambda: dq.env_dims(_dqn_ContinuousActions()), TypeError, "env"),
    (lambda: dq.train(_dqn_CounterEnv(), episodes=0), ValueError, "episodes"),
    (lambda: dq.train(_dqn_CounterEnv(), config="fast"), TypeError, "config"),
    (lambda: dq.train(envs.CartPole(), _DQN_CFG(), 1, eval_env=envs.Pendulum()), ValueError,
     "eval_env"),
    (lambda: dq.train(envs.CartPole(), _DQN_CFG(), 1, eval_env=object()), TypeError, "eval_env"),
    (lambda: _dqn_counter_run(reward_fn=3), TypeError, "reward_fn"),
    (lambda: _dqn_counter_run(reward_fn=lambda s: np.zeros(len(s))), TypeError, "reward_fn"),
    (lambda: _dqn_counter_run(reward_fn=lambda s, rng: s[:, 0] > 2), TypeError, "reward_fn"),
    (lambda: _dqn_counter_run(reward_fn=lambda s, rng: np.zeros(len(s) - 1)), ValueError,
     "reward_fn"),
    (lambda: _dqn_counter_run(reward_fn=lambda s, rng: np.full(len(s), np.nan)), ValueError,
     "reward_fn"),
    (lambda: dq.train(_dqn_CounterEnv(reset_shape=(1, 2)), _DQN_CFG(eval_every=0), 1), ValueError,
     "env observation"),
    (lambda: dq.train(_dqn_CounterEnv(step_shape=(2, 1)), _DQN_CFG(eval_every=0), 1), ValueError,
     "env observation"),
]


@pytest.mark.parametrize("call,exc,argument", _DQN_BAD_INPUTS)
def test_dqn_bad_input_raises_naming_the_argument(call, exc, argument):
    with pytest.raises(exc, match=rf"^{argument}\b"):   # the message starts with the argument
        call()
