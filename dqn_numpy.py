"""Deep Q-learning in plain NumPy: the learner behind every expert and imitating agent.

Paper map [1]
    Appendix table "Implementation details"          -> DQNConfig (values marked "paper")
    Sec. 3.3, a DQN on rewards fixed at episode end  -> train(env, config, reward_fn=...)
    DQN [7], target network [8], double DQN [11]     -> DQNAgent.loss_and_grad
Notation
    s, a, r, s'   state (d,), action in {0, ..., A−1}, reward, next state;  B batch size
    Q, Q⁻         online and target networks, Q(s, ·) of shape (A,)
    y, δ, ρ       Bellman target, TD error δ = Q(s, a) − y, TD loss ρ(δ)
Use: ``history, agent = train(env, DQNConfig(seed=0))``, env from envs.py or Gymnasium.
Test: ``python -m pytest tests/test_dqn_numpy.py dqn_numpy.py``

References (numbered as in the README)
    [1] I. Sebag, S. Cohen, M. P. Deisenroth. Combining expert demonstrations, arXiv:2307.10810.
    [7] V. Mnih et al. Playing Atari with deep reinforcement learning. arXiv:1312.5602, 2013.
    [8] V. Mnih et al. Human-level control through deep RL. Nature 518:529-533, 2015.
    [9] D. P. Kingma, J. Ba. Adam: a method for stochastic optimization. ICLR 2015.
    [10] P. J. Huber. Robust estimation of a location parameter. Ann. Math. Stat. 35, 1964.
    [11] H. van Hasselt, A. Guez, D. Silver. Deep RL with double Q-learning. AAAI 2016.
"""
import dataclasses
import inspect
import math
import numbers

import numpy as np

# The learner's random streams, spawned from DQNConfig.seed in DQNAgent.__init__ alone
_STREAMS = ("init", "explore", "replay", "env_reset", "eval", "reward", "eval_reward")
_FIELDS = ("obs", "action", "reward", "next_obs", "terminated")  # a transition (s, a, r, s', ·)


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """Every DQN hyperparameter; "paper" marks a value of the appendix table of [1].
    >>> DQNConfig().lr, DQNConfig().buffer_size, DQNConfig().hidden
    (0.001, 2000, (64, 64))
    """

    seed: int = 0
    """Root of every stream: init, exploration, replay, env resets, evaluation, rewards."""
    hidden: tuple = (64, 64)
    """Widths of the ReLU hidden layers (not in the paper)."""
    lr: float = 1e-3
    """Adam step size, in (0, 1] (paper: 1e-3)."""
    gamma: float = 0.99
    """Discount factor γ (paper: 0.99)."""
    buffer_size: int = 2000
    """Replay memory capacity in transitions (paper: 2000)."""
    batch_size: int = 32
    """Transitions per gradient update (paper: 32)."""
    eps_start: float = 1.0
    """ε of the first episode (paper: 1)."""
    eps_end: float = 0.01
    """ε once the decay is over, at most eps_start (paper: 0.01)."""
    eps_decay_episodes: int = 75
    """Episodes of the linear decay eps_start -> eps_end (not in the paper; see epsilon_at)."""
    max_steps: int = 200
    """Step cap of an episode, a truncation (paper: 200)."""
    learning_starts: int = 500
    """Transitions stored before the first update (not in the paper)."""
    train_every: int = 1
    """Environment steps per gradient update (not in the paper; 1 as in [7])."""
    target_update_every: int = 200
    """Updates between hard copies Q⁻ <- Q [8] (not in the paper)."""
    double_dqn: bool = True
    """Bootstrap with Q⁻(s', argmax_a Q(s', a)) [11] instead of max_a Q⁻(s', a) [8]."""
    loss: str = "huber"
    """TD loss ρ: "huber" [10] (bounded gradient, as in [8]) or "mse" (δ²/2)."""
    huber_delta: float = 1.0
    """Huber threshold κ: ρ(δ) = δ²/2 for |δ| ≤ κ, κ|δ| − κ²/2 beyond."""
    reward_scale: float = 1.0
    """Factor on the rewards stored in replay (the logged returns are unscaled)."""
    adam_beta1: float = 0.9
    """Adam first-moment decay β1 [9]."""
    adam_beta2: float = 0.999
    """Adam second-moment decay β2 [9]."""
    adam_eps: float = 1e-8
    """Adam ε in the denominator [9]."""
    flush_every: int = 50
    """Adam steps between flushes of tiny moments (0: never); see Adam.step."""
    flush_threshold: float = 1e-30
    """Moments below it in magnitude are flushed to 0 (a step moves by ≤ lr·threshold/ε)."""
    eval_every: int = 10
    """Episodes between greedy evaluations in train (0: none, and no keep-best)."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation, from the same start states every time."""
    keep_best: bool = True
    """train returns the best evaluated weights, not the last (a small replay forgets)."""
    dtype: str = "float32"
    """Floats of networks, Adam and replay: "float32", PyTorch's (and the benchmark peer's)."""

    def __post_init__(self):
        _check_config(self)

    @classmethod
    def from_dict(cls, fields):
        """The config whose ``dataclasses.asdict`` is the dict ``fields`` (e.g. read back from
        JSON, where the tuple ``hidden`` became a list): every field, no other key, as defaults
        filled in would hide a stale record (``DQNConfig(**changes)`` fills them)."""
        if not isinstance(fields, dict):
            raise TypeError(f"fields must be a dict of DQNConfig's fields, got {fields!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        if fields.keys() != names:
            raise ValueError(f"fields must hold every DQNConfig field and no other key, got "
                             f"{sorted(names - fields.keys())} missing, "
                             f"{list(fields.keys() - names)} unknown")
        hidden = fields["hidden"]
        return cls(**{**fields, "hidden": tuple(hidden) if isinstance(hidden, list) else hidden})


class MLP:
    """ReLU multilayer perceptron; its weights are views into one flat parameter vector.

    Layer l: z_l = W_l h_{l−1} + b_l, h_l = relu(z_l), the last layer linear. A batch is a
    stack of rows, so ``W[l]`` holds W_lᵀ (n_{l−1}, n_l) and the code reads z = h @ W + b;
    ``b[l]`` (n_l,); views into ``params``, ``dW[l]``, ``db[l]`` into ``grad``. ``sizes`` =
    (n_0, ..., n_L); ``rng`` draws W_l, b_l from U(±1/√n_{l−1}) (PyTorch's nn.Linear).
    >>> net = MLP((3, 5, 2), np.random.default_rng(0))
    >>> net.params.size, net.forward(np.zeros((4, 3))).shape
    (32, (4, 2))
    """

    def __init__(self, sizes, rng, dtype=np.float64):
        self.sizes = tuple(sizes)
        shapes = list(zip(self.sizes[:-1], self.sizes[1:]))     # (n_{l−1}, n_l) per layer
        n = sum(i * o + o for i, o in shapes)
        self.params = np.empty(n, dtype)                         # [W_1, b_1, W_2, b_2, ...]
        self.grad = np.zeros(n, dtype)                           # the same layout
        self.W, self.b, self.dW, self.db = [], [], [], []   # per layer, views as above
        k = 0
        for i, o in shapes:
            self.W.append(self.params[k:k + i * o].reshape(i, o))
            self.dW.append(self.grad[k:k + i * o].reshape(i, o))
            k += i * o
            self.b.append(self.params[k:k + o])
            self.db.append(self.grad[k:k + o])
            k += o
            bound = 1.0 / math.sqrt(i)
            self.W[-1][...] = rng.uniform(-bound, bound, (o, i)).T   # drawn as W_l (n_l, n_{l−1})
            self.b[-1][...] = rng.uniform(-bound, bound, o)

    def forward(self, x):
        """Outputs h_L (B, n_L) of inputs x (B, n_0); keeps [h_0..h_L] in ``h`` for backward."""
        h = x.astype(self.params.dtype, copy=False)
        self.h = [h]
        for l, (W, b) in enumerate(zip(self.W, self.b)):
            z = h @ W                                     # z_l = W_l h_{l−1} + b_l   (B, n_l)
            z += b
            if l < len(self.W) - 1:
                np.maximum(z, 0.0, out=z)                 # h_l = relu(z_l), in place
            self.h.append(z)
            h = z
        return h

    def backward(self, dy):
        """dL/dparams (the ``grad`` vector, overwritten) from dL/dy (B, n_L), after forward."""
        g = dy                                            # dL/dz_L = dL/dy (linear output)
        for l in reversed(range(len(self.W))):
            np.matmul(self.h[l].T, g, out=self.dW[l])     # dL/dW_l = Σ_B dL/dz_l h_{l−1}ᵀ
            g.sum(axis=0, out=self.db[l])                 # dL/db_l = Σ_B dL/dz_l
            if l > 0:                                     # dL/dz_{l−1} = W_lᵀ dL/dz_l ⊙ 1[z>0]
                g = g @ self.W[l].T                       # (B, n_{l−1})
                np.multiply(g, self.h[l] > 0, out=g)      # z > 0 ⇔ h > 0
        return self.grad


class Adam:
    """Adam [9] on one flat parameter vector, in place, with explicit bias correction.

    m_t = β1 m_{t−1} + (1 − β1) g,   v_t = β2 v_{t−1} + (1 − β2) g²,   m_0 = v_0 = 0,
    m̂_t = m_t / (1 − β1ᵗ),  v̂_t = v_t / (1 − β2ᵗ),  θ ← θ − lr m̂_t / (√v̂_t + ε).
    >>> p = np.array([1.0, 1.0])
    >>> Adam(p, lr=0.1).step(np.array([5.0, -0.5]))   # first step: θ − lr·sign(g)
    >>> p
    array([0.9, 1.1])
    """

    def __init__(self, params, lr=1e-3, beta1=0.9, beta2=0.999, eps=1e-8, flush_every=0,
                 flush_threshold=1e-30):
        self.params, self.lr, self.beta1, self.beta2, self.eps = params, lr, beta1, beta2, eps
        self.flush_every, self.flush_threshold = flush_every, flush_threshold
        self.m, self.v = np.zeros_like(params), np.zeros_like(params)   # m_0 = v_0 = 0
        self.t = 0
        self._tmp = np.empty_like(params)                 # scratch: g terms, then the step

    def step(self, grad):
        """One update of ``params`` from the gradient ``grad`` (same shape)."""
        self.t += 1
        tmp = self._tmp                                   # SPEED (in place): no temporaries
        self.m *= self.beta1
        self.m += np.multiply(grad, 1.0 - self.beta1, out=tmp)     # m_t = β1 m_{t−1} + (1 − β1) g
        self.v *= self.beta2
        np.multiply(grad, grad, out=tmp)
        tmp *= 1.0 - self.beta2
        self.v += tmp                                               # v_t = β2 v_{t−1} + (1 − β2) g²
        # SPEED (bias corrections on scalars, not arrays): lr m̂_t / (√v̂_t + ε)
        #   = (lr / (1 − β1ᵗ)) m_t / (√v_t / √(1 − β2ᵗ) + ε)
        np.sqrt(self.v, out=tmp)
        tmp *= 1.0 / math.sqrt(1.0 - self.beta2 ** self.t)
        tmp += self.eps                                             # √v̂_t + ε
        np.divide(self.m, tmp, out=tmp)
        tmp *= self.lr / (1.0 - self.beta1 ** self.t)
        self.params -= tmp                                          # θ − lr m̂_t / (√v̂_t + ε)
        # SPEED (subnormal flush): a dead unit's moments decay into subnormal floats, ~100x
        # slower on x86, and m stays there (β1·m rounds to m); zeroing moves θ ≤ lr·thr/ε.
        if self.flush_every and self.t % self.flush_every == 0:
            for moment in (self.m, self.v):
                moment[np.abs(moment) < self.flush_threshold] = 0.0


class ReplayBuffer:
    """A ring buffer of the last ``capacity`` transitions (s, a, r, s', terminated) [7]:
    slot ``pos`` is written next (the oldest once full); ``sample`` draws uniformly.
    >>> buf = ReplayBuffer(3, 1, np.random.default_rng(0))
    >>> buf.add(np.arange(5.0)[:, None], np.zeros(5, int), np.arange(5.0),
    ...         np.arange(5.0)[:, None], np.zeros(5, bool))
    >>> buf.size, sorted(set(buf.sample(100)["reward"].tolist()))   # 0, 1 overwritten
    (3, [2.0, 3.0, 4.0])
    """

    def __init__(self, capacity, obs_dim, rng, dtype=np.float64):
        self.capacity = _check_int("capacity", capacity, 1)
        obs_dim = _check_int("obs_dim", obs_dim, 1)
        self.rng = rng
        self.size, self.pos = 0, 0                        # filled slots, slot written next
        self.obs = np.zeros((capacity, obs_dim), dtype)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.reward = np.zeros(capacity, dtype)
        self.next_obs = np.zeros((capacity, obs_dim), dtype)
        self.terminated = np.zeros(capacity, dtype=bool)
        self._uniforms, self._next = np.empty(0), 0       # U[0, 1) draws, the first unused

    def add(self, obs, action, reward, next_obs, terminated):
        """Store n transitions in time order (arrays of leading dimension n)."""
        n = len(action)
        first = max(0, n - self.capacity)                 # n > capacity: the newest survive
        slots = (self.pos + np.arange(first, n)) % self.capacity
        for name, values in zip(_FIELDS, (obs, action, reward, next_obs, terminated)):
            getattr(self, name)[slots] = np.asarray(values)[first:]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size):
        """``batch_size`` transitions drawn uniformly with replacement: a dict of arrays."""
        if self.size == 0:
            raise ValueError("ReplayBuffer is empty (size=0): add transitions before sampling")
        # SPEED (uniforms drawn in chunks): a Generator call costs more than the gathers, so
        # one call serves 64 batches; slot = floor(u · size) with u ~ U[0, 1), below size
        if self._next + batch_size > len(self._uniforms):
            self._uniforms = self.rng.random(64 * batch_size)
            self._next = 0
        u = self._uniforms[self._next:self._next + batch_size]
        self._next += batch_size
        idx = (u * self.size).astype(np.intp)                  # (B,) uniform on filled slots
        return {name: getattr(self, name).take(idx, axis=0) for name in _FIELDS}

    def stored(self):
        """The filled slots in slot order, a dict of arrays like ``sample``."""
        return {name: getattr(self, name)[:self.size].copy() for name in _FIELDS}


def epsilon_at(episode, config):
    """ε of episode ``episode`` (0-based) of the ε-greedy policy [7]: linear from
    eps_start to eps_end over eps_decay_episodes episodes, then eps_end. Per episode, not
    per step: one schedule suits CartPole (first episodes ~20 steps) and Pendulum (200).
    >>> cfg = DQNConfig(eps_start=1.0, eps_end=0.2, eps_decay_episodes=10)
    >>> [round(epsilon_at(e, cfg), 3) for e in (0, 5, 9, 10, 50)]
    [1.0, 0.6, 0.28, 0.2, 0.2]
    """
    if _check_int("episode", episode, 0) >= config.eps_decay_episodes:
        return config.eps_end
    frac = episode / config.eps_decay_episodes
    return config.eps_start + (config.eps_end - config.eps_start) * frac


class DQNAgent:
    """DQN [7] with a hard-synchronised target network [8] and, by default, the double-DQN
    target [11], trained by Adam [9] on uniform replay. ``rngs``: a Generator per _STREAMS
    name, spawned from ``SeedSequence(config.seed)`` here, the one seeding place; the agent
    uses "init", "explore", "replay", and `train` the others."""

    def __init__(self, obs_dim, n_actions, config=None, action_start=0):
        config = DQNConfig() if config is None else config
        if not isinstance(config, DQNConfig):
            raise TypeError(f"config must be a DQNConfig, got {type(config).__name__}")
        self.obs_dim = _check_int("obs_dim", obs_dim, 1)
        self.n_actions = _check_int("n_actions", n_actions, 1)
        self.action_start = _check_int("action_start", action_start, -2**62)   # Discrete's start
        self.config = config
        children = np.random.SeedSequence(config.seed).spawn(len(_STREAMS))
        self.rngs = {name: np.random.default_rng(c) for name, c in zip(_STREAMS, children)}
        self.explore_rng = self.rngs["explore"]
        sizes = (self.obs_dim, *config.hidden, self.n_actions)
        dtype = np.dtype(config.dtype)
        self.online = MLP(sizes, self.rngs["init"], dtype)
        self.target = MLP(sizes, self.rngs["init"], dtype)
        self.sync_target()                       # Q⁻ = Q: the target's own draws are dropped
        self.optim = Adam(self.online.params, config.lr, config.adam_beta1, config.adam_beta2,
                          config.adam_eps, config.flush_every, config.flush_threshold)
        self.buffer = ReplayBuffer(config.buffer_size, self.obs_dim, self.rngs["replay"], dtype)
        self.n_updates = 0

    def sync_target(self):
        """Target-network sync [8]: Q⁻ <- Q (copy the online weights)."""
        self.target.params[...] = self.online.params

    def q_values(self, obs):
        """Q(obs, ·) (n_actions,) of one observation (obs_dim,)."""
        x = np.asarray(obs, dtype=float)
        if x.shape != (self.obs_dim,):
            _check_obs("obs", obs, self.obs_dim)
        q = self.online.forward(x[None])[0]                            # (A,)
        if not math.isfinite(q.sum()):                   # SPEED (one check): bad obs or weights
            _check_obs("obs", obs, self.obs_dim)
            raise FloatingPointError(f"Q-values are not finite: the weights have diverged "
                                     f"(a smaller lr={self.config.lr!r} or reward_scale="
                                     f"{self.config.reward_scale!r} may help)")
        return q

    def greedy_action(self, obs):
        """argmax_a Q(obs, a), an int: the env's action, action_start + the index of Q."""
        return self.action_start + int(self.q_values(obs).argmax())

    def act(self, obs, epsilon):
        """ε-greedy: a uniformly random action with probability ``epsilon``, else greedy."""
        if self.explore_rng.random() < epsilon:
            return self.action_start + int(self.explore_rng.integers(self.n_actions))
        return self.greedy_action(obs)

    def update(self):
        """One Adam step on the TD loss of a uniform replay batch; returns the loss."""
        loss, grad = self.loss_and_grad(self.buffer.sample(self.config.batch_size))
        self.optim.step(grad)
        self.n_updates += 1
        if self.n_updates % self.config.target_update_every == 0:
            self.sync_target()       # target-network sync: Q⁻ <- Q every target_update_every
        return loss

    def loss_and_grad(self, batch):
        """Mean TD loss L = (1/B) Σ_i ρ(δ_i) of a batch (a dict like ``ReplayBuffer.sample``)
        and dL/dparams, the online network's ``grad`` vector (overwritten by the next call).

        The Bellman target of [8], with the double-DQN choice of a* [11] by default:
            y = r + γ (1 − terminated) Q⁻(s', a*),   a* = argmax_a Q(s', a)  (double_dqn)
                                                     a* = argmax_a Q⁻(s', a) (otherwise),
        δ = Q(s, a) − y, and ρ is the Huber loss [10] of threshold κ = huber_delta, or δ²/2.
        y is a constant: no gradient flows through Q⁻ or Q(s', ·)."""
        cfg = self.config
        B, s2 = len(batch["action"]), batch["next_obs"]              # batch size, s' (B, d)
        rows = np.arange(B)
        q_next = self.target.forward(s2)                              # Q⁻(s', ·)   (B, A)
        chooser = self.online.forward(s2) if cfg.double_dqn else q_next   # a* by Q [11] or Q⁻
        a_star = chooser.argmax(axis=1)                               # a* (B,)
        # no bootstrap on termination (1 − terminated = 0); a truncation (time limit) was
        # stored with terminated = False, so it bootstraps
        y = cfg.gamma * q_next[rows, a_star]
        y[batch["terminated"]] = 0.0
        y += batch["reward"]                                          # y (B,)
        q = self.online.forward(batch["obs"])                         # Q(s, ·) (B, A), last
        delta = q[rows, batch["action"]] - y                          # δ (B,)
        # ρ(δ) = c (δ − c/2) with c = ρ'(δ): Huber c = clip(δ, −κ, κ) gives δ²/2 for |δ| ≤ κ
        # and κ|δ| − κ²/2 beyond; mse c = δ gives δ²/2
        c = np.clip(delta, -cfg.huber_delta, cfg.huber_delta) if cfg.loss == "huber" else delta
        loss = c @ (delta - 0.5 * c) / B                              # (1/B) Σ_i ρ(δ_i)
        dq = np.zeros_like(q)
        dq[rows, batch["action"]] = c / B                             # dL/dQ(s, ·): a only
        return float(loss), self.online.backward(dq)


def env_dims(env, name="env"):
    """(obs_dim, n_actions) of ``env``: its ``obs_dim``/``n_actions`` (envs.py) or its Gymnasium
    spaces, a 1-D observation Box and a Discrete(n, start) action space (actions start..start+n−1,
    ``action_space.start`` the agent's action_start in `train`); errors blame the argument ``name``."""
    if hasattr(env, "obs_dim") and hasattr(env, "n_actions"):
        return int(env.obs_dim), int(env.n_actions)
    observations = getattr(env, "observation_space", None)
    shape = getattr(observations, "shape", None)
    if shape is None or len(shape) != 1:
        raise TypeError(f"{name} must have obs_dim and n_actions, or Gymnasium spaces with a 1-D "
                        f"observation Box (one env, not a vector env), got "
                        f"{env if observations is None else observations!r}")
    space = getattr(env, "action_space", None)
    if "Discrete" not in [c.__name__ for c in type(space).__mro__]:
        raise TypeError(f"{name} must have a Discrete action space (the DQN picks one of n "
                        f"actions), got {space!r}: continuous actions (a Box) must be "
                        f"discretised first, as envs.Pendulum does with its torques")
    return int(shape[0]), int(space.n)


def _env_spec(env, name, expected=None, of=None):
    """(obs_dim, n_actions, action start) of ``env``, which must be ``expected`` (``of``'s)."""
    spec = (*env_dims(env, name), int(getattr(getattr(env, "action_space", None), "start", 0)))
    if expected is not None and spec != expected:
        raise ValueError(f"{name} must have the (obs_dim, n_actions, action start) of {of}, "
                         f"{expected}, got {spec}")
    return spec


def rollout(env, policy, seed, max_steps=None):
    """One episode of ``policy`` (obs -> action) from ``env.reset(seed=seed)``, to its end or
    ``max_steps`` steps (None: no cap). Returns (states, return): s_1..s_n (n, obs_dim), the
    observation after every step (what a ``reward_fn`` sees; a demonstration), and the return."""
    if not callable(policy):
        raise TypeError(f"policy must be callable (obs -> action), got {policy!r}")
    if max_steps is not None:
        _check_int("max_steps", max_steps, 1)
    obs, _ = env.reset(seed=seed)
    total, states = 0.0, []
    while max_steps is None or len(states) < max_steps:
        obs, r, terminated, truncated, _ = env.step(policy(obs))   # advance the observation
        total += float(r)
        states.append(np.array(obs, dtype=float))
        if terminated or truncated:
            break
    return np.array(states), total


def evaluate(agent, env, episodes, seed):
    """Greedy (ε = 0) returns (episodes,) of ``agent`` on ``env``, each episode capped at
    ``agent.config.max_steps``; the reset seeds are drawn from ``seed``. ``env`` must have the
    agent's (obs_dim, n_actions, action start)."""
    if not isinstance(agent, DQNAgent):
        raise TypeError(f"agent must be a DQNAgent, got {type(agent).__name__}")
    _env_spec(env, "env", (agent.obs_dim, agent.n_actions, agent.action_start), "agent")
    episodes = _check_int("episodes", episodes, 1)
    rng = np.random.default_rng(_check_int("seed", seed, 0))
    return np.array([rollout(env, agent.greedy_action, int(rng.integers(2**31 - 1)),
                             agent.config.max_steps)[1] for _ in range(episodes)])


def train(env, config=None, episodes=300, reward_fn=None, eval_env=None):
    """Train a DQN on ``env``: the learner of paper Sec. 3.3, rewards fixed at episode end.

    Each step takes an ε-greedy action and, once ``learning_starts`` transitions are stored,
    updates every ``train_every`` steps. Every episode, in training and in evaluation, stops
    after ``config.max_steps`` steps (200 by default) if the env has not ended it, also where
    the env's own limit is longer (CartPole-v1: 500); that stop is a truncation. At an
    episode's end its rewards are fixed, the env's or ``reward_fn(next_observations, rng)``
    ((n, obs_dim) states s_1..s_n -> (n,) real; ``rng`` a Generator for the reward's own
    randomness, such as directions), scaled by ``reward_scale`` and stored in replay: env and
    imitation rewards share one code path. Every ``eval_every`` episodes and at the last, the
    greedy policy plays ``eval_episodes`` episodes of ``eval_env`` (default ``env``) from fixed
    start states, scored by the mean true return, or the mean imitation return with
    ``reward_fn`` (no true reward reaches an imitator); ``keep_best`` returns the best-scoring
    weights. Streams (DQNAgent): env resets from "env_reset", start states from "eval"; ``rng``
    is "reward" in training and, in scoring, "eval_reward" re-seeded at each evaluation, so
    evaluating never changes what the agent trains on and every checkpoint is scored with the
    same draws.

    Returns (history, agent). history: per episode "return" (true), "imitation_return" (of
    reward_fn; NaN without), "length", "loss" (mean TD loss; NaN if no update), "epsilon"; per
    evaluation "eval_episode" (1-based), "eval_return" (mean true greedy return), "eval_score";
    "best_episode" (0-d), the episode of the returned weights.
    """
    config = DQNConfig() if config is None else config     # DQNAgent checks its type
    episodes = _check_int("episodes", episodes, 1)
    _check_reward_fn(reward_fn)
    eval_env = env if eval_env is None else eval_env
    obs_dim, n_actions, start = _env_spec(env, "env")
    _env_spec(eval_env, "eval_env", (obs_dim, n_actions, start), "env")
    agent = DQNAgent(obs_dim, n_actions, config, action_start=start)
    rngs = agent.rngs
    T = config.max_steps
    # the same start states and reward draws at every evaluation: checkpoints compete alike
    eval_seeds = [int(rngs["eval"].integers(2**31 - 1)) for _ in range(config.eval_episodes)]
    score_seed = int(rngs["eval_reward"].integers(2**31 - 1))
    states = np.empty((T + 1, obs_dim))                  # s_0..s_n of the current episode
    actions, env_rewards = np.empty(T, int), np.empty(T)   # a_0..a_{n−1}, r_1..r_n
    hist = {k: np.full(episodes, np.nan) for k in ("return", "imitation_return", "loss")}
    hist["length"] = np.zeros(episodes, dtype=np.int64)
    hist["epsilon"] = np.array([epsilon_at(ep, config) for ep in range(episodes)])
    evals = []                                           # (episode, mean return, score)
    best_score, best_params, best_episode = -math.inf, None, episodes
    steps = 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=int(rngs["env_reset"].integers(2**31 - 1)))
        states[0] = _check_obs("env observation", obs, obs_dim)
        losses = []
        for t in range(T):
            a = agent.act(states[t], hist["epsilon"][ep])
            obs, env_rewards[t], terminated, truncated, _ = env.step(a)
            # advance the observation: the next step acts on s_{t+1}
            states[t + 1] = _check_obs("env observation", obs, obs_dim)
            actions[t] = a - agent.action_start         # replay holds the index of Q
            steps += 1
            if agent.buffer.size >= max(config.learning_starts, config.batch_size) \
                    and steps % config.train_every == 0:
                losses.append(agent.update())
                if not math.isfinite(losses[-1]):
                    r = np.abs(agent.buffer.reward[:agent.buffer.size]).max()
                    raise FloatingPointError(
                        f"the TD loss became {losses[-1]} at episode {ep}: the stored rewards "
                        f"(max |r| {r:.3g}, reward_scale={config.reward_scale!r} applied) or "
                        f"lr={config.lr!r} are too large")
            if terminated or truncated:
                break
        n = t + 1
        s_next = states[1:n + 1]                         # s_1..s_n
        rewards = env_rewards[:n]
        if reward_fn is not None:
            rewards = _check_rewards(reward_fn(s_next.copy(), rngs["reward"]), n)
            hist["imitation_return"][ep] = rewards.sum()
        # only a termination stops the bootstrap; a truncation (env's or max_steps) does not
        term = (np.arange(n) == n - 1) & terminated      # True at most at the last step
        agent.buffer.add(states[:n], actions[:n], config.reward_scale * rewards, s_next, term)
        hist["return"][ep] = env_rewards[:n].sum()
        hist["length"][ep] = n
        hist["loss"][ep] = np.mean(losses) if losses else np.nan
        if config.eval_every and ((ep + 1) % config.eval_every == 0 or ep == episodes - 1):
            runs = [rollout(eval_env, agent.greedy_action, s, T) for s in eval_seeds]
            score = mean_return = np.mean([g for _, g in runs])
            if reward_fn is not None:
                score_rng = np.random.default_rng(score_seed)
                score = np.mean([_check_rewards(reward_fn(x, score_rng), len(x)).sum()
                                 for x, _ in runs])
            evals.append((ep + 1, mean_return, score))
            if score >= best_score:                      # ties: the later, longer-trained
                best_score = score
                best_params = agent.online.params.copy()
                best_episode = ep + 1
    if config.keep_best and best_params is not None:
        agent.online.params[...] = best_params
        agent.sync_target()
    ev = np.array(evals, dtype=float).reshape(-1, 3)
    hist.update(eval_episode=ev[:, 0].astype(np.int64), eval_return=ev[:, 1], eval_score=ev[:, 2],
                best_episode=np.array(best_episode if config.keep_best else episodes))
    return hist, agent


def _check_config(c):                                    # numpy scalars stored as int, float
    at_least_one = ("buffer_size", "batch_size", "max_steps", "train_every",
                    "target_update_every", "eval_episodes")
    unit = {"gamma": "[0, 1]", "eps_start": "[0, 1]", "eps_end": "[0, 1]", "lr": "(0, 1]",
            "adam_beta1": "[0, 1)", "adam_beta2": "[0, 1)"}      # other floats: (0, inf)
    for f in dataclasses.fields(c):
        value = getattr(c, f.name)
        if f.type is int:
            value = _check_int(f.name, value, 1 if f.name in at_least_one else 0)
        elif f.type is float:
            value = _check_real(f.name, value, unit.get(f.name, "(0, inf)"))
        elif f.type is bool and type(value) is not bool:
            raise TypeError(f"{f.name} must be a bool, got {value!r}")
        object.__setattr__(c, f.name, value)             # frozen: the one write, at creation
    if type(c.hidden) is not tuple or not c.hidden:
        raise TypeError(f"hidden must be a non-empty tuple of ints, got {c.hidden!r}")
    object.__setattr__(c, "hidden", tuple(_check_int("hidden widths", w, 1) for w in c.hidden))
    for name, allowed in (("loss", ("huber", "mse")), ("dtype", ("float32", "float64"))):
        if getattr(c, name) not in allowed:
            raise ValueError(f"{name} must be one of {allowed}, got {getattr(c, name)!r}")
    if c.eps_end > c.eps_start:
        raise ValueError(f"eps_end must be <= eps_start={c.eps_start!r}, got {c.eps_end!r}")
    if c.batch_size > c.buffer_size:
        raise ValueError(f"batch_size must be <= buffer_size={c.buffer_size}, got {c.batch_size}")


def _check_int(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def _check_real(name, value, interval):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number in {interval}, got {value!r}")
    inside = {"(0, inf)": 0 < value, "[0, 1]": 0 <= value <= 1, "[0, 1)": 0 <= value < 1,
              "(0, 1]": 0 < value <= 1}[interval]
    if not (math.isfinite(value) and inside):
        raise ValueError(f"{name} must be a real number in {interval}, got {value!r}")
    return float(value)


def _check_reward_fn(reward_fn):
    if reward_fn is None:
        return
    if not callable(reward_fn):
        raise TypeError(f"reward_fn must be callable or None, got {reward_fn!r}")
    try:
        inspect.signature(reward_fn).bind(None, None)
    except TypeError:
        raise TypeError(f"reward_fn must take (next_observations, rng), got {reward_fn!r}") from None


def _check_obs(name, obs, obs_dim):
    x = np.asarray(obs, dtype=float)
    if x.shape != (obs_dim,) or not np.isfinite(x).all():
        raise ValueError(f"{name} must be finite of shape ({obs_dim},), got {obs!r}")
    return x


def _check_rewards(rewards, n):
    r = np.asarray(rewards)
    if r.dtype.kind not in "iuf":
        raise TypeError(f"reward_fn must return real (int or float) rewards, got dtype {r.dtype}")
    if r.shape != (n,) or not np.isfinite(r).all():
        raise ValueError(f"reward_fn must return {n} finite rewards (shape ({n},)), got {r!r}")
    return r.astype(float)
