"""Tests of dqn_numpy.py: gradients, Adam, replay, Bellman targets, train, learning."""
import dataclasses
import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import dqn_numpy as dq
import envs


def _rel_err(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(a) + np.linalg.norm(b), 1e-300)


def _fd_grad(f, params, h=1e-6):
    """Central finite differences of the scalar f() w.r.t. the array ``params`` (in place)."""
    g = np.empty_like(params)
    for i, old in enumerate(params.copy()):
        params[i] = old + h
        fp = f()
        params[i] = old - h
        g[i], params[i] = (fp - f()) / (2 * h), old
    return g


def _filled_agent(config, reward_scale=1.0, n=300):
    """An agent (d = 4, A = 3) whose replay holds n random transitions, 20% terminal."""
    agent, rng = dq.DQNAgent(4, 3, config), np.random.default_rng(0)
    agent.buffer.add(rng.normal(size=(n, 4)), rng.integers(0, 3, n),
                     reward_scale * rng.normal(size=n), rng.normal(size=(n, 4)),
                     rng.random(n) < 0.2)
    return agent


def _td_errors(agent, batch):
    """δ_i = Q(s_i, a_i) − y_i transition by transition, the Bellman target written out here."""
    out, chooser = [], agent.online if agent.config.double_dqn else agent.target
    fields = ("obs", "action", "reward", "next_obs", "terminated")
    for s, a, r, s2, term in zip(*(batch[k] for k in fields)):
        a_star = int(np.argmax(chooser.forward(s2[None])[0]))
        y = r if term else r + agent.config.gamma * agent.target.forward(s2[None])[0][a_star]
        out.append(agent.online.forward(s[None])[0][a] - y)
    return np.array(out)


class _CounterEnv:
    """Deterministic env: obs (t, last action), reward 10 t + a at step t (1-based); the
    episode ends after ``length`` steps, terminated or truncated."""
    obs_dim, n_actions = 2, 3

    def __init__(self, length=5, terminate=True, reset_shape=(2,), step_shape=(2,)):
        self.length, self.terminate, self.t = length, terminate, 0
        self.shapes = reset_shape, step_shape

    def reset(self, seed=None):
        self.t = 0
        return np.array([0.0, -1.0], np.float32).reshape(self.shapes[0]), {}

    def step(self, action):
        self.t += 1
        end = self.t >= self.length
        obs = np.array([self.t, action], np.float32).reshape(self.shapes[1])   # as Gymnasium
        return obs, 10.0 * self.t + action, end and self.terminate, end and not self.terminate, {}


def _counter_run(length=5, terminate=True, episodes=4, reward_fn=None, reset_shape=(2,),
                 step_shape=(2,), **cfg):
    cfg = dq.DQNConfig(**{"seed": 0, "learning_starts": 10**6, "eval_every": 0, **cfg})
    return dq.train(_CounterEnv(length, terminate, reset_shape, step_shape), cfg, episodes,
                    reward_fn=reward_fn)


@pytest.mark.parametrize("sizes,batch", [((3, 5, 2), 4), ((4, 64, 64, 2), 32),
                                         ((2, 7, 3, 5, 1), 6), ((6, 1), 3)])
def test_mlp_gradient_matches_finite_differences(sizes, batch):
    rng = np.random.default_rng(1)
    net = dq.MLP(sizes, rng)
    x = rng.normal(size=(batch, sizes[0]))
    w = rng.normal(size=(batch, sizes[-1]))          # L = Σ w ⊙ y, so dL/dy = w
    net.forward(x)
    g = net.backward(w.copy()).copy()
    fd = _fd_grad(lambda: float(np.sum(w * net.forward(x))), net.params)
    assert _rel_err(g, fd) < 1e-6


def test_mlp_forward_is_relu_of_affine_layers_with_linear_output():
    net = dq.MLP((3, 4, 2), np.random.default_rng(0))
    x = np.random.default_rng(1).normal(size=(5, 3))
    h = np.maximum(x @ net.W[0] + net.b[0], 0.0)                  # W[l] is W_lᵀ (n_{l−1}, n_l)
    np.testing.assert_allclose(net.forward(x), h @ net.W[1] + net.b[1], rtol=1e-14)
    bound = 1 / np.sqrt(3)
    assert np.abs(net.W[0]).max() <= bound and np.abs(net.W[0]).max() > 0.7 * bound
    b = dq.MLP((4, 200), np.random.default_rng(0)).b[0]     # biases U(−1/2, 1/2) as W
    assert -0.5 <= b.min() < -0.45 and 0.45 < b.max() <= 0.5


@pytest.mark.parametrize("loss,kappa,double", [("huber", 1.0, True), ("huber", 2.5, True),
                         ("huber", 1.0, False), ("mse", 1.0, True), ("mse", 1.0, False)])
def test_loss_and_grad_give_the_mean_td_loss_of_the_bellman_target_and_its_gradient(loss, kappa,
                                                                                    double):
    cfg = dq.DQNConfig(hidden=(8,), batch_size=64, loss=loss, huber_delta=kappa,
                       double_dqn=double, gamma=0.9, dtype="float64")
    agent = _filled_agent(cfg, reward_scale=6.0)
    agent.target.params[:] = np.random.default_rng(4).normal(size=agent.target.params.size)
    batch = agent.buffer.sample(64)
    s2, d = batch["next_obs"], _td_errors(agent, batch)
    # the two networks disagree on a* for some s', and |δ| lies on both sides of κ
    assert np.sum(agent.online.forward(s2).argmax(1) != agent.target.forward(s2).argmax(1)) > 5
    assert 5 < batch["terminated"].sum() < 59 and 5 < np.sum(np.abs(d) > kappa) < 59
    huber = np.where(np.abs(d) <= kappa, 0.5 * d**2, kappa * (np.abs(d) - 0.5 * kappa))
    value, g = agent.loss_and_grad(batch)
    assert value == pytest.approx((huber if loss == "huber" else 0.5 * d**2).mean(), rel=1e-12)
    g = g.copy()                                       # the next call overwrites it
    assert _rel_err(g, _fd_grad(lambda: agent.loss_and_grad(batch)[0], agent.online.params)) < 1e-6


@pytest.mark.parametrize("kw", [{}, dict(lr=0.01, beta1=0.8, beta2=0.99, eps=1e-3)])
def test_adam_takes_bias_corrected_steps_by_the_formula(kw):
    defaults = dict(lr=1e-3, beta1=0.9, beta2=0.999, eps=1e-8)        # Kingma and Ba's
    lr, b1, b2, eps = {**defaults, **kw}.values()
    p = np.array([1.0, -2.0, 0.5])
    opt, expected, m, v = dq.Adam(p, **kw), p.copy(), 0.0, 0.0
    for t, g in ((1, np.array([0.3, -4.0, 1e-9])), (2, np.array([-1.0, 2.0, 0.5]))):
        opt.step(g)
        m, v = b1 * m + (1 - b1) * g, b2 * v + (1 - b2) * g**2
        expected -= lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + eps)
        np.testing.assert_allclose(p, expected, rtol=1e-13)           # params, in place
    np.testing.assert_allclose(np.r_[opt.m, opt.v], np.r_[m, v], rtol=1e-14)


def test_adam_flushes_only_tiny_moments_only_every_flush_every_steps():
    opt = dq.Adam(np.zeros(4), lr=1e-3, beta1=0.5, beta2=0.5, flush_every=2)   # threshold 1e-30
    opt.m[:] = [5e-320, -1e-31, 1e-20, 4e-30]
    opt.v[:] = [5e-320, 1e-31, 1e-20, 4e-30]
    opt.step(np.zeros(4))
    assert opt.m[0] > 0 and opt.m[1] < 0                # step 1: no flush yet
    opt.step(np.zeros(4))
    assert opt.m.tolist() == [0.0, 0.0, 0.25e-20, 1e-30] == opt.v.tolist()   # 1e-30 stays
    never = dq.Adam(np.zeros(1))                       # flush_every=0 by default: no flush,
    never.m[:] = never.v[:] = 5e-320                   # and a subnormal moment stays there
    for _ in range(200):
        never.step(np.zeros(1))
    assert 0 < never.m[0] < np.finfo(float).tiny and 0 < never.v[0]


def test_agent_hands_the_config_to_adam_and_flushes_every_flush_every_updates():
    cfg = dq.DQNConfig(lr=0.25, adam_beta1=0.5, adam_beta2=0.75, adam_eps=0.125)
    optim = dq.DQNAgent(2, 2, cfg).optim
    assert (optim.lr, optim.beta1, optim.beta2, optim.eps) == (0.25, 0.5, 0.75, 0.125)
    agent = _filled_agent(dq.DQNConfig(flush_every=2, flush_threshold=1.0))
    agent.update()
    assert np.count_nonzero(agent.optim.m) > 1000
    agent.update()                                     # every moment is below the threshold
    assert not agent.optim.m.any() and not agent.optim.v.any()


def test_replay_is_a_ring_that_keeps_the_newest_capacity_transitions():
    buf = dq.ReplayBuffer(5, 2, np.random.default_rng(0))
    for start in (0, 3, 6):                            # 9 transitions into 5 slots
        r = np.arange(start, start + 3, dtype=float)
        buf.add(np.c_[r, r], np.ones(3, int), r, np.c_[r, -r], r > 6)
    st = buf.stored()
    assert buf.size == 5 and buf.pos == 4 and st["action"].tolist() == [1] * 5
    assert st["reward"].tolist() == [5.0, 6.0, 7.0, 8.0, 4.0]       # slot 3 got transition 8
    np.testing.assert_array_equal(np.c_[st["obs"], st["next_obs"]],
                                  st["reward"][:, None] * [1.0, 1.0, 1.0, -1.0])
    assert st["terminated"].tolist() == [False, False, True, True, False]
    buf = dq.ReplayBuffer(3, 1, np.random.default_rng(0))
    buf.add(np.zeros((1, 1)), [0], [-1.0], np.zeros((1, 1)), [False])
    r = np.arange(7.0)                                 # one add of more than the capacity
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
    q0 = float(agent.online.forward(np.zeros((1, 2)))[0, 0])
    bootstrap = 0.5 * float(agent.target.forward(s2[:1])[0].max())   # γ max_a Q⁻(s', a)
    expected = 0.5 * ((q0 - 1.0) ** 2 + (q0 - 1.0 - bootstrap) ** 2) / 2
    assert abs(bootstrap) > 1e-2
    assert agent.loss_and_grad(batch)[0] == pytest.approx(expected, rel=1e-12)
    # train stores terminated = True at a terminal end only: not at the env's or max_steps' cut
    _, agent = _counter_run(length=5, terminate=True, episodes=3)
    assert agent.buffer.stored()["terminated"].tolist() == ([False] * 4 + [True]) * 3
    _, agent = _counter_run(length=5, terminate=False, episodes=3)   # env truncates
    assert agent.buffer.size == 15 and not agent.buffer.stored()["terminated"].any()
    hist, agent = _counter_run(length=50, terminate=True, episodes=2, max_steps=7)
    assert hist["length"].tolist() == [7, 7] and not agent.buffer.stored()["terminated"].any()
    hist, _ = dq.train(_CounterEnv(length=500), dq.DQNConfig(eval_every=1, eval_episodes=1), 1)
    assert hist["length"].tolist() == [200]            # the default cap, not the env's 500
    assert 10 * 200 * 201 / 2 <= hist["eval_return"][0] <= 10 * 200 * 201 / 2 + 2 * 200


def test_train_advances_the_observation_and_stores_transitions_in_time_order():
    hist, agent = _counter_run(length=4, episodes=3, reward_scale=0.5)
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


def test_reward_fn_rewards_reach_replay_in_time_order_and_score_the_checkpoints():
    seen = []                                          # rewards increase in time: order shows
    hist, agent = _counter_run(length=6, episodes=3, reward_scale=2.0, reward_fn=lambda s, rng:
                               seen.append(s.copy()) or 0.25 + s[:, 0] ** 2)
    st = agent.buffer.stored()
    assert [len(s) for s in seen] == [6, 6, 6]
    np.testing.assert_array_equal(np.concatenate(seen), st["next_obs"])
    np.testing.assert_array_equal(st["reward"], 2.0 * (0.25 + st["next_obs"][:, 0] ** 2))
    np.testing.assert_array_equal(hist["imitation_return"], [0.25 * 6 + 91.0] * 3)
    assert np.all(hist["return"] >= 210.0)             # the true return, never reward_fn's
    hist, _ = _counter_run(length=5, episodes=4, eval_every=2, eval_episodes=2,
                           reward_fn=lambda s, rng: np.full(len(s), 3.0))
    assert hist["eval_score"].tolist() == [15.0, 15.0] and np.all(hist["eval_return"] >= 150.0)
    assert hist["best_episode"] == 4                   # ties: the later checkpoint


def _noisy_reward(s, rng):
    """A reward that draws from its rng, as SMMOTIL's directions do."""
    return -np.abs(s[:, 0]) + 0.01 * rng.standard_normal(len(s))


def test_reward_fn_trains_on_the_reward_stream_and_scores_on_a_reseeded_other():
    rngs = []
    cfg = dq.DQNConfig(seed=3, learning_starts=10**6, eval_every=2, eval_episodes=2, max_steps=9)
    hist, agent = dq.train(envs.Pendulum(), cfg, 6,
                           reward_fn=lambda s, rng: rngs.append(rng) or _noisy_reward(s, rng))
    assert len(rngs) == 6 + 3 * 2                      # every 2 episodes: 2 train, 2 eval calls
    assert all(isinstance(rng, np.random.Generator) for rng in rngs)
    assert all((rng is agent.rngs["reward"]) == (i % 4 < 2) for i, rng in enumerate(rngs))
    # the same weights, start states and reward draws at every evaluation: equal scores
    assert len(set(hist["eval_score"].tolist())) == 1
    assert hist["imitation_return"][0] != hist["imitation_return"][1]   # fresh noise in training
    other, _ = dq.train(envs.Pendulum(), dataclasses.replace(cfg, seed=4), 6,
                        reward_fn=_noisy_reward)
    assert not np.array_equal(hist["eval_score"], other["eval_score"])
    cfgs = [dq.DQNConfig(seed=2, learning_starts=40, batch_size=16, max_steps=20, eval_every=e,
                         eval_episodes=2, keep_best=False) for e in (10, 0)]
    (h10, a10), (h0, a0) = [dq.train(envs.Pendulum(), c, 25, reward_fn=_noisy_reward) for c in cfgs]
    # so evaluating never changes what the agent trains on
    assert len(h10["eval_episode"]) == 3 and len(h0["eval_episode"]) == 0
    for key in ("imitation_return", "return", "loss"):
        np.testing.assert_array_equal(h10[key], h0[key], err_msg=key)
    np.testing.assert_array_equal(a10.online.params, a0.online.params)
    assert np.isfinite(h10["loss"][-1])                # learning was on


def test_updates_follow_learning_starts_and_train_every_and_sync_the_target_on_schedule():
    _, agent = _counter_run(length=9, episodes=6, learning_starts=20, batch_size=8,
                            train_every=4)
    # replay holds 9 e transitions during episode e; updates at global steps 28..54 ≡ 0 mod 4
    assert agent.n_updates == len([s for s in range(28, 55) if s % 4 == 0]) == 7
    assert np.isfinite(agent.online.params).all()      # keep_best without evaluations: kept
    _, agent = _counter_run(length=10, episodes=3, learning_starts=0, batch_size=12)
    assert agent.n_updates == 10                       # batch_size still gates: from episode 3
    _, agent = _counter_run(length=9, episodes=3, learning_starts=18, batch_size=8)
    assert agent.n_updates == 9                        # exactly learning_starts stored: updates
    agent = _filled_agent(dq.DQNConfig(target_update_every=3))
    start, synced = agent.target.params.copy(), []
    for _ in range(7):
        agent.update()
        synced.append(np.array_equal(agent.target.params, agent.online.params))
    assert synced == [False, False, True, False, False, True, False]   # Q⁻ <- Q every 3 updates
    assert not np.array_equal(agent.target.params, start)


def test_epsilon_decays_linearly_per_episode_and_act_explores_with_probability_epsilon():
    cfg = dq.DQNConfig(eps_start=0.9, eps_end=0.3, eps_decay_episodes=4)
    assert [dq.epsilon_at(e, cfg) for e in range(7)] == pytest.approx(
        [0.9, 0.75, 0.6, 0.45, 0.3, 0.3, 0.3], abs=1e-15)
    assert dq.epsilon_at(4, cfg) == 0.3 and dq.epsilon_at(1000, cfg) == 0.3
    hist, _ = _counter_run(episodes=6, eps_start=0.9, eps_end=0.3, eps_decay_episodes=4)
    assert hist["epsilon"].tolist() == [dq.epsilon_at(e, cfg) for e in range(6)]
    assert dq.epsilon_at(3, dq.DQNConfig(eps_decay_episodes=0)) == 0.01
    agent, obs = dq.DQNAgent(4, 3, dq.DQNConfig(seed=1)), np.array([0.1, -0.2, 0.3, 0.0])
    greedy = agent.greedy_action(obs)
    acts = np.array([agent.act(obs, 0.6) for _ in range(6000)])
    # a non-greedy action has probability 0.6 · 2/3 = 0.4
    assert abs(np.mean(acts != greedy) - 0.4) < 0.03 and set(acts.tolist()) == {0, 1, 2}
    assert all(agent.act(obs, 0.0) == greedy for _ in range(100))


def test_rollout_and_evaluate_play_from_the_seeded_reset_to_the_end_or_max_steps():
    states, total = dq.rollout(_CounterEnv(length=5), lambda obs: 2, seed=0)
    np.testing.assert_array_equal(states, [[t, 2.0] for t in range(1, 6)])   # s_1..s_n
    assert states.dtype == np.float64 and total == 10.0 * 15 + 2 * 5   # from the env's float32
    states, total = dq.rollout(_CounterEnv(length=50), lambda obs: 0, seed=0, max_steps=3)
    assert len(states) == 3 and total == 60.0
    assert dq.rollout(_CounterEnv(length=50), lambda obs: 0, seed=0, max_steps=1)[1] == 10.0
    returns = dq.evaluate(dq.DQNAgent(2, 3, dq.DQNConfig(max_steps=4)), _CounterEnv(50), 3, 0)
    assert returns.shape == (3,) and np.all((returns >= 100.0) & (returns <= 108.0))
    env = envs.Pendulum()
    env.reset(seed=5)
    states, _ = dq.rollout(envs.Pendulum(), lambda obs: 4, seed=5, max_steps=3)
    np.testing.assert_array_equal(states[0], env.step(4)[0])
    agent = dq.DQNAgent(3, 5, dq.DQNConfig(max_steps=20))
    r7 = dq.evaluate(agent, envs.Pendulum(), 3, seed=7)
    assert r7.tolist() == dq.evaluate(agent, envs.Pendulum(), 3, seed=7).tolist()
    assert len(set(r7.tolist())) == 3 and not np.array_equal(r7, dq.evaluate(agent, env, 3, 8))


def test_evaluations_play_eval_env_from_fixed_starts_and_keep_best_returns_the_best_weights():
    cfg = dq.DQNConfig(learning_starts=10**6, eval_every=1, eval_episodes=2, max_steps=7)
    hist, _ = dq.train(_CounterEnv(length=4), cfg, 3, eval_env=_CounterEnv(length=50))
    assert np.all((hist["eval_return"] >= 280) & (hist["eval_return"] <= 294))   # 7 steps
    hist, _ = dq.train(envs.Pendulum(), dataclasses.replace(cfg, max_steps=30), 3)
    assert len(set(hist["eval_return"].tolist())) == 1  # same weights, same start states
    cfg = dq.DQNConfig(seed=0, learning_starts=100, eval_every=3, eval_episodes=3)
    hist, agent = dq.train(envs.CartPole(), cfg, episodes=15)
    scores = hist["eval_score"]
    best = hist["eval_episode"][len(scores) - 1 - np.argmax(scores[::-1])]   # last of the max
    assert hist["best_episode"] == best < 15 and len(set(scores.tolist())) > 1
    np.testing.assert_array_equal(hist["eval_score"], hist["eval_return"])
    last_cfg = dataclasses.replace(cfg, keep_best=False)
    _, at_best = dq.train(envs.CartPole(), last_cfg, int(best))
    np.testing.assert_array_equal(agent.online.params, at_best.online.params)
    np.testing.assert_array_equal(agent.target.params, agent.online.params)
    h_last, last = dq.train(envs.CartPole(), last_cfg, 15)
    assert h_last["best_episode"] == 15
    assert not np.array_equal(last.online.params, agent.online.params)


def test_the_seed_alone_fixes_every_stream_and_training_bit_for_bit():
    a, b = dq.DQNAgent(3, 5, dq.DQNConfig(seed=7)), dq.DQNAgent(3, 5, dq.DQNConfig(seed=7))
    assert list(a.rngs) == ["init", "explore", "replay", "env_reset", "eval", "reward",
                            "eval_reward"]
    assert a.explore_rng is a.rngs["explore"] and a.buffer.rng is a.rngs["replay"]
    first = [rng.integers(2**62) for rng in a.rngs.values()]
    assert len(set(first)) == len(first)               # independent streams
    assert first == [rng.integers(2**62) for rng in b.rngs.values()]
    cfg = dq.DQNConfig(seed=3, learning_starts=100, eval_every=5)
    h1, a1 = dq.train(envs.CartPole(), cfg, episodes=25)
    h2, a2 = dq.train(envs.CartPole(), cfg, episodes=25)
    for key in h1:
        assert np.array_equal(h1[key], h2[key], equal_nan=True), key
    assert np.array_equal(a1.online.params, a2.online.params) and not np.isnan(h1["loss"][-1])
    h3, _ = dq.train(envs.CartPole(), dataclasses.replace(cfg, seed=4), episodes=25)
    assert not np.array_equal(h1["return"], h3["return"])


@pytest.mark.filterwarnings("error")                   # no mean of an empty list of losses
def test_history_has_the_contract_keys_and_lengths():
    hist, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=1, eval_every=3), episodes=5)
    assert all(hist[k].shape == (5,) for k in ("return", "imitation_return", "length", "loss",
                                               "epsilon"))
    assert sorted(hist) == sorted(["return", "imitation_return", "length", "loss", "epsilon",
                                   "eval_episode", "eval_return", "eval_score", "best_episode"])
    assert np.isnan(hist["imitation_return"]).all() and np.isnan(hist["loss"]).all()
    assert hist["eval_episode"].tolist() == [3, 5] and hist["best_episode"].shape == ()
    assert hist["length"].dtype == hist["eval_episode"].dtype == np.int64
    assert hist["epsilon"][0] == 1.0 and np.all(np.diff(hist["epsilon"]) < 0)
    hist, agent = dq.train(_CounterEnv(length=1))      # the defaults: DQNConfig(), 300 episodes
    assert hist["return"].shape == (300,) and agent.config == dq.DQNConfig()


class _StartEnv(_CounterEnv):
    """_CounterEnv whose actions are Discrete(3, start=-1): -1, 0, 1, and nothing else."""
    action_space = envs.Discrete(3, start=-1)

    def step(self, action):
        assert action in (-1, 0, 1), action
        self.given.append(action)
        return super().step(action)


def test_train_and_evaluate_drive_a_discrete_start_and_replay_holds_the_q_index():
    env = _StartEnv(length=20)
    env.given = []
    cfg = dq.DQNConfig(seed=0, learning_starts=10, batch_size=4, eval_every=1, eval_episodes=1)
    hist, agent = dq.train(env, cfg, episodes=3)
    assert set(env.given) == {-1, 0, 1} and agent.action_start == -1
    assert set(agent.buffer.stored()["action"].tolist()) == {0, 1, 2}       # Q's indices
    assert agent.greedy_action(np.zeros(2)) == agent.q_values(np.zeros(2)).argmax() - 1
    env.given = []
    assert dq.evaluate(agent, env, 2, 0).shape == (2,) and set(env.given) <= {-1, 0, 1}
    plain = _CounterEnv()                              # the same sizes, actions from 0
    with pytest.raises(ValueError, match=r"^eval_env\b.*\(2, 3, -1\).*\(2, 3, 0\)"):
        dq.train(env, cfg, episodes=1, eval_env=plain)
    with pytest.raises(ValueError, match=r"^env\b.*\(2, 3, -1\).*\(2, 3, 0\)"):
        dq.evaluate(agent, plain, 1, 0)


def test_a_non_finite_td_loss_stops_training_naming_the_reward_scale_and_lr():
    with pytest.raises(FloatingPointError, match=r"(?s)reward_scale=1\.0.*lr=0\.001"), \
            np.errstate(over="ignore", invalid="ignore"):
        _counter_run(10, episodes=30, learning_starts=20, batch_size=4,
                     reward_fn=lambda s, rng: np.full(len(s), 1e308))


def test_accepted_configs_hold_python_numbers_and_survive_asdict_and_json():
    cfg = dq.DQNConfig(seed=np.int64(3), lr=np.float32(0.5), hidden=(np.int32(8), 4),
                       gamma=np.float64(0.9), double_dqn=False, loss="mse")
    assert cfg == dq.DQNConfig(seed=3, lr=float(np.float32(0.5)), hidden=(8, 4), gamma=0.9,
                               double_dqn=False, loss="mse")
    assert [type(x) for x in (cfg.seed, cfg.lr, cfg.hidden[0], cfg.gamma, cfg.eps_end)] == \
        [int, float, int, float, float]
    fields = json.loads(json.dumps(dataclasses.asdict(cfg)))         # hidden: a list in JSON
    assert dq.DQNConfig.from_dict(fields) == cfg == dq.DQNConfig.from_dict(dataclasses.asdict(cfg))
    agent = dq.DQNAgent(np.int64(2), np.int16(3), cfg)
    assert type(agent.obs_dim) is int and type(agent.n_actions) is int
    edges = dict(gamma=0.0, eps_start=0.0, eps_end=0.0, adam_beta1=0.0, adam_beta2=0.0,
                 hidden=(1,), seed=0, eval_every=0, learning_starts=0, eps_decay_episodes=0)
    assert dataclasses.asdict(dq.DQNConfig(**edges)).items() >= edges.items()
    assert dq.DQNConfig(gamma=1.0, eps_start=1.0, eps_end=1.0).gamma == 1.0
    assert dq.DQNConfig(eps_start=0.5, eps_end=0.5).eps_end == 0.5   # ε may stay constant
    assert dq.DQNConfig(buffer_size=32, batch_size=32).batch_size == 32
    assert dq.DQNAgent(4, 1).greedy_action(np.zeros(4)) == 0
    assert dq.DQNAgent(1, 2).greedy_action(np.zeros(1)) in (0, 1)


def test_float32_agent_matches_the_float64_loss_and_gradient_to_float32_precision():
    agents = [_filled_agent(dq.DQNConfig(dtype=t, hidden=(16,))) for t in ("float32", "float64")]
    for agent in agents:
        agent.target.params[:] = 0.05                  # Q⁻ ≠ Q
    # the same replay draws from the same data, stored in float32 and in float64
    (l32, g32), (l64, g64) = (agent.loss_and_grad(agent.buffer.sample(32)) for agent in agents)
    assert abs(l32 - l64) < 1e-5 * abs(l64) and _rel_err(g32, g64) < 1e-5
    a32 = agents[0]
    assert {x.dtype for x in (a32.online.params, g32, a32.target.params, a32.optim.m, a32.optim.v,
            a32.buffer.obs, a32.buffer.next_obs, a32.buffer.reward, a32.q_values(np.zeros(4)))} \
        == {np.dtype(np.float32)} and a32.buffer.terminated.dtype == bool
    np.testing.assert_array_equal(a32.online.params, agents[1].online.params.astype(np.float32))


def test_diverged_weights_raise_floating_point_error():
    agent = dq.DQNAgent(4, 2)
    agent.online.params[:] = np.inf
    with pytest.raises(FloatingPointError, match="^Q-values"), np.errstate(invalid="ignore"):
        agent.greedy_action(np.ones(4))                # inf − inf in the matmul: NaN Q-values


def _gym_like(obs_shape, action_space=None, **attrs):
    """A Gymnasium-like env: an observation space of ``obs_shape``, ``action_space``, attrs."""
    return SimpleNamespace(observation_space=SimpleNamespace(shape=obs_shape),
                           action_space=action_space, **attrs)


def test_env_dims_reads_our_envs_and_gymnasium_spaces():
    spaces = _gym_like((6,), envs.Discrete(5), obs_dim=6)   # obs_dim alone: not our envs'
    assert dq.env_dims(envs.Pendulum()) == (3, 5) and dq.env_dims(spaces) == (6, 5)


def test_a_discrete_gymnasium_env_trains_through_the_same_code_path_and_a_continuous_is_refused():
    gym = pytest.importorskip("gymnasium", reason="Gymnasium is the test oracle env")
    env = gym.make("CartPole-v1", max_episode_steps=200)
    assert not hasattr(env, "obs_dim")                 # read from the spaces
    hist, agent = dq.train(env, dq.DQNConfig(seed=0, learning_starts=50), episodes=10)
    assert agent.obs_dim == 4 and agent.n_actions == 2
    assert hist["length"].sum() == agent.buffer.size and np.isfinite(hist["loss"][-1])
    env = gym.make("Pendulum-v1")                      # its actions: a Box
    with pytest.raises(TypeError, match=rf"^env\b.*{re.escape(repr(env.action_space))}"):
        dq.train(env)


@pytest.mark.parametrize("fields,exc", [   # the field at fault is the last one given
    *[({name: 0}, ValueError) for name in ("buffer_size", "batch_size", "max_steps", "train_every",
                                           "target_update_every", "eval_episodes")],
    ({"seed": -1}, ValueError),
    ({"lr": 0.0}, ValueError), ({"lr": math.inf}, ValueError), ({"lr": 1e308}, ValueError), ({"gamma": math.nan}, ValueError),
    ({"gamma": 1.5}, ValueError), ({"eps_start": 1.5}, ValueError), ({"eps_end": -0.5}, ValueError),
    ({"adam_beta1": 1.0}, ValueError), ({"adam_beta2": 1.0}, ValueError),
    ({"lr": "0.1"}, TypeError), ({"reward_scale": True}, TypeError), ({"seed": True}, TypeError),
    ({"batch_size": 32.0}, TypeError), ({"double_dqn": 1}, TypeError),
    ({"loss": "l1"}, ValueError), ({"dtype": "float16"}, ValueError),
    ({"hidden": [64]}, TypeError), ({"hidden": ()}, TypeError), ({"hidden": (64, 0)}, ValueError),
    ({"hidden": (64.0,)}, TypeError), ({"eps_start": 0.0, "eps_end": 1.0}, ValueError),
    ({"buffer_size": 100, "batch_size": 200}, ValueError)])
def test_dqnconfig_refuses_a_bad_field_naming_it_and_its_value(fields, exc):
    name, value = list(fields.items())[-1]
    if name == "hidden" and type(value) is tuple and value:
        value = value[-1]                              # a bad width is named alone
    with pytest.raises(exc, match=rf"^{name}\b.*{re.escape(repr(value))}"):
        dq.DQNConfig(**fields)


# (call, exception, the argument its message starts with, a piece of the value it shows)
_BAD_CALLS = [
    (lambda: dq.DQNAgent(0, 2), ValueError, "obs_dim", "0"),
    (lambda: dq.DQNAgent(4, 0), ValueError, "n_actions", "0"),
    (lambda: dq.DQNAgent(4, 2, config={}), TypeError, "config", "dict"),
    (lambda: dq.DQNAgent(4, 2, action_start=0.5), TypeError, "action_start", "0.5"),
    (lambda: dq.DQNAgent(4, 2).greedy_action(np.zeros(3)), ValueError, "obs", "([0., 0., 0.])"),
    (lambda: dq.DQNAgent(4, 2).greedy_action([0.0, np.nan, 0.0, 0.0]), ValueError, "obs", "nan"),
    (lambda: dq.ReplayBuffer(3, 1, None).sample(2), ValueError, "ReplayBuffer", "size=0"),
    (lambda: dq.ReplayBuffer(0, 4, np.random.default_rng(0)), ValueError, "capacity", "0"),
    (lambda: dq.ReplayBuffer(3, 0, np.random.default_rng(0)), ValueError, "obs_dim", "0"),
    (lambda: dq.ReplayBuffer(2.5, 4, np.random.default_rng(0)), TypeError, "capacity", "2.5"),
    (lambda: dq.epsilon_at(-1, dq.DQNConfig()), ValueError, "episode", "-1"),
    (lambda: dq.epsilon_at(1.5, dq.DQNConfig()), TypeError, "episode", "1.5"),
    (lambda: dq.DQNConfig.from_dict({"lr": 1e-3}), ValueError, "fields", "'hidden'"),
    (lambda: dq.DQNConfig.from_dict({**dataclasses.asdict(dq.DQNConfig()), "lr2": 1}), ValueError,
     "fields", "'lr2'"),
    (lambda: dq.DQNConfig.from_dict([("lr", 1e-3)]), TypeError, "fields", "[('lr', 0.001)]"),
    (lambda: dq.rollout(_CounterEnv(), int, 0, max_steps=0), ValueError, "max_steps", "0"),
    (lambda: dq.rollout(_CounterEnv(), "not callable", 0), TypeError, "policy", "'not callable'"),
    (lambda: dq.evaluate(dq.DQNAgent(2, 3), _CounterEnv(), 0, 0), ValueError, "episodes", "0"),
    (lambda: dq.evaluate(dq.DQNAgent(2, 3), _CounterEnv(), 1, -1), ValueError, "seed", "-1"),
    (lambda: dq.evaluate(dq.DQNAgent(4, 3), envs.CartPole(), 3, 0), ValueError, "env", "(4, 2, 0)"),
    (lambda: dq.evaluate(dq.DQNAgent(3, 2), envs.CartPole(), 3, 0), ValueError, "env", "(4, 2, 0)"),
    (lambda: dq.evaluate(lambda obs: 0, envs.CartPole(), 3, 0), TypeError, "agent", "function"),
    (lambda: dq.env_dims(object()), TypeError, "env", "<object object"),
    (lambda: dq.env_dims(_gym_like((8, 8), envs.Discrete(5))), TypeError, "env", "(8, 8)"),
    (lambda: dq.env_dims(_gym_like((6,))), TypeError, "env", "None"),
    (lambda: dq.env_dims(_gym_like((6,), SimpleNamespace(low=-2.0))), TypeError, "env", "low=-2."),
    (lambda: dq.env_dims(_gym_like((6,), SimpleNamespace(n=3))), TypeError, "env", "namespace(n=3)"),
    (lambda: dq.train(_CounterEnv(), episodes=0), ValueError, "episodes", "0"),
    (lambda: dq.train(_CounterEnv(), config="fast"), TypeError, "config", "str"),
    (lambda: dq.train(envs.CartPole(), eval_env=envs.Pendulum()), ValueError, "eval_env", "(3, 5, 0)"),
    (lambda: dq.train(envs.CartPole(), eval_env=object()), TypeError, "eval_env", "<object object"),
    (lambda: _counter_run(reward_fn=3), TypeError, "reward_fn", "3"),
    (lambda: _counter_run(reward_fn=lambda s: s[:, 0]), TypeError, "reward_fn", "<lambda>"),
    (lambda: _counter_run(reward_fn=lambda s, rng: s[:, 0] > 2), TypeError, "reward_fn", "bool"),
    (lambda: _counter_run(reward_fn=lambda s, r: s[1:, 0]), ValueError, "reward_fn", "([2., 3."),
    (lambda: _counter_run(reward_fn=lambda s, r: s[:, 0] * np.nan), ValueError, "reward_fn", "nan"),
    (lambda: _counter_run(1, episodes=1, reset_shape=(1, 2)), ValueError, "env observation",
     "[[ 0., -1.]]"),
    (lambda: _counter_run(1, episodes=1, step_shape=(2, 1)), ValueError, "env observation",
     "[[1.],"),
]


@pytest.mark.parametrize("call,exc,argument,shown", _BAD_CALLS)
def test_a_bad_argument_raises_naming_it_and_its_value(call, exc, argument, shown):
    with pytest.raises(exc, match=rf"(?s)^{argument}\b.*{re.escape(shown)}"):
        call()


@pytest.mark.slow
@pytest.mark.parametrize("name,episodes,untrained_below,bar", [("CartPole", 100, 40.0, 120.0),
                                                               ("Pendulum", 40, -1000.0, -500.0)])
def test_the_default_dqn_learns_in_a_few_episodes(name, episodes, untrained_below, bar):
    # greedy mean return, measured (seed 0): CartPole 182.1 after 100 episodes (untrained 9.6),
    # Pendulum −172.4 after 40 (untrained −1510.5; a random policy about −1185)
    cfg = dq.DQNConfig(seed=0)
    untrained = dq.DQNAgent(*dq.env_dims(envs.make(name)), cfg)   # the same initial weights
    assert dq.evaluate(untrained, envs.make(name), 10, seed=123).mean() < untrained_below
    _, agent = dq.train(envs.make(name), cfg, episodes)
    assert dq.evaluate(agent, envs.make(name), 10, seed=123).mean() > bar


@pytest.mark.slow
@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_an_imitating_agent_learns_the_swing_up_from_the_ot_reward_alone(method):
    smmotil = pytest.importorskip("smmotil", reason="the OT reward is smmotil.py's")
    data = Path(dq.__file__).resolve().parent / "data" / "experts_pendulum-length.npz"
    if not data.exists():                              # a copy of dqn_numpy.py alone
        pytest.skip(f"needs the repository's demonstrations, {data}")
    with np.load(data) as z:                           # Table 1's five demonstrations
        reward_fn = smmotil.imitation_reward_fn(method, [z[f"states_{p}"] for p in range(5)], 0)
    cfg = dq.DQNConfig(seed=0, keep_best=False, eval_every=0)   # as the experiment
    hist, agent = dq.train(envs.Pendulum(version="v0"), cfg, 50, reward_fn=reward_fn)
    assert np.isfinite(hist["imitation_return"]).all()  # the agent: l = m = 1, as experts v0
    # true greedy return, measured (seed 0): scotil −133.4, smmotil −131.1; random about −1185
    assert dq.evaluate(agent, envs.Pendulum(version="v0"), 10, seed=100).mean() > -600
