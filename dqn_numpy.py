"""Deep Q-learning in plain NumPy: the learner behind every expert and imitating agent.

Paper map (combining_experts_ot.tex)
    Appendix table "Implementation details"  -> DQNConfig (paper values marked "paper")
    Sec. 3.3 "Algorithmic Details" (a DQN trained on episode-end rewards) -> train
    DQN of [7] (TD target, replay, ε-greedy) with the target network of [8] -> DQNAgent

Notation
    s, a, r, s'     state (obs_dim,), action in {0..A-1}, reward, next state
    Q(s, ·)         online network output (A,);  Q⁻ the target network
    y               TD target r + γ(1 − terminated)·Q⁻(s', a*), a* = argmax_a Q(s', a)
                    (double DQN [11]; a* = argmax_a Q⁻(s', a) with double_dqn=False)
    B, A, d         batch size, number of actions, observation dimension

Layout used for speed (see DQNConfig and benchmarks): every layer stores [W | b] as one
(out, in+1) block of a single flat parameter vector; activations are kept transposed,
(features+1, B), with a constant row of ones that applies the bias inside the matmul.

Run:  python dqn_numpy.py   (trains CartPole from envs.py)
Test: python -m pytest -q test_smmotil.py ; python -m pytest --doctest-modules dqn_numpy.py

References (numbered as in the README)
    [1] I. Sebag, S. Cohen, M. P. Deisenroth. On combining expert demonstrations in imitation
        learning via optimal transport (the paper, shared/paper/combining_experts_ot.tex).
    [7] V. Mnih et al. Playing Atari with deep reinforcement learning. arXiv:1312.5602, 2013.
    [8] V. Mnih et al. Human-level control through deep RL. Nature 518:529-533, 2015.
    [9] D. P. Kingma, J. Ba. Adam: a method for stochastic optimization. ICLR 2015.
    [10] P. J. Huber. Robust estimation of a location parameter. Ann. Math. Stat. 35, 1964.
    [11] H. van Hasselt, A. Guez, D. Silver. Deep RL with double Q-learning. AAAI 2016.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass

import numpy as np

# Order of the independent random streams spawned from DQNConfig.seed.
_STREAMS = ("init", "explore", "replay", "env_reset", "eval")


@dataclass(frozen=True)
class DQNConfig:
    """Every DQN hyperparameter; the paper's appendix table where it gives one [1].

    Examples
    --------
    >>> DQNConfig().lr, DQNConfig().buffer_size, DQNConfig().hidden
    (0.001, 2000, (64, 64))
    """

    seed: int = 0
    """Root of every random stream (init, exploration, replay, env resets, evaluation)."""
    hidden: tuple = (64, 64)
    """ReLU hidden widths (not in the paper): 64-64 meets both issue-3 bars (benchmarks.py --quality-bars)."""
    lr: float = 1e-3
    """Adam step size (paper: 1e-3)."""
    gamma: float = 0.99
    """Discount factor (paper: 0.99)."""
    buffer_size: int = 2000
    """Replay memory capacity in transitions (paper: 2000)."""
    batch_size: int = 32
    """Transitions per gradient update (paper: 32)."""
    eps_start: float = 1.0
    """Initial ε of the ε-greedy policy (paper: 1)."""
    eps_end: float = 0.01
    """Final ε (paper: 0.01)."""
    eps_decay_episodes: int = 75
    """Episodes of the linear ε decay (not in the paper); see epsilon_at for the measurements."""
    max_steps: int = 200
    """Episode step cap, a truncation (paper: 200); the envs already truncate at 200."""
    learning_starts: int = 500
    """Stored transitions before the first update (not in the paper; not tuned)."""
    train_every: int = 1
    """Env steps per gradient update (not in the paper); 1 as in [7]."""
    target_update_every: int = 200
    """Updates between hard target copies [8] (not in paper); Pendulum 8/10 seeds, 7/10 at 500."""
    double_dqn: bool = True
    """Bootstrap with Q⁻(s', argmax Q(s', ·)) [11]; Pendulum bar: 8/10 seeds, 2/4 without."""
    loss: str = "huber"
    """'huber' [10] (bounded gradient, as [8]) or 'mse'; both 2/4 Pendulum seeds (no double)."""
    huber_delta: float = 1.0
    """Huber threshold κ: quadratic for |δ| ≤ κ, linear beyond (as in [8])."""
    reward_scale: float = 1.0
    """Factor on rewards entering replay (returns logged unscaled); 0.1 gave the same 8/10."""
    adam_beta1: float = 0.9
    """Adam first-moment decay [9]."""
    adam_beta2: float = 0.999
    """Adam second-moment decay [9]."""
    adam_eps: float = 1e-8
    """Adam ε in the denominator [9]."""
    flush_every: int = 50
    """Updates between zeroing Adam moments below flush_threshold (0 disables); speed lever."""
    flush_threshold: float = 1e-30
    """Moments below this are zeroed: a step changes by ≤ lr·1e-30/ε; keeps x86 off subnormals."""
    eval_every: int = 10
    """Episodes between greedy evaluations (0 disables evaluation and keep-best)."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation, same start states each time (20 did not help Pendulum)."""
    keep_best: bool = True
    """Return the best evaluated weights: 2000-transition replay forgets (CartPole final 2/10)."""

    def __post_init__(self):
        _check_int("seed", self.seed, low=0)
        if not (isinstance(self.hidden, tuple) and len(self.hidden) >= 1):
            raise TypeError(f"hidden must be a non-empty tuple of ints, got {self.hidden!r}")
        for h in self.hidden:
            _check_int("hidden entries", h, low=1)
        for name in ("buffer_size", "batch_size", "max_steps", "train_every",
                     "target_update_every", "eval_episodes"):
            _check_int(name, getattr(self, name), low=1)
        for name in ("eps_decay_episodes", "learning_starts", "flush_every", "eval_every"):
            _check_int(name, getattr(self, name), low=0)
        for name in ("lr", "huber_delta", "reward_scale", "adam_eps", "flush_threshold"):
            _check_real(name, getattr(self, name), positive=True)
        for name in ("gamma", "eps_start", "eps_end"):
            _check_real(name, getattr(self, name), lo=0.0, hi=1.0)
        for name in ("adam_beta1", "adam_beta2"):
            v = getattr(self, name)
            _check_real(name, v, lo=0.0, hi=1.0)
            if v == 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {v!r}")
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size must be <= buffer_size={self.buffer_size}, "
                             f"got {self.batch_size!r}")
        if self.loss not in ("huber", "mse"):
            raise ValueError(f"loss must be 'huber' or 'mse', got {self.loss!r}")
        for name in ("keep_best", "double_dqn"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")


def _check_int(name, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int >= {low}, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")


def _check_real(name, value, positive=False, lo=None, hi=None):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if lo is not None and not lo <= value <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")


def _rngs(seed):
    """Independent Generators, one per named stream, from ``SeedSequence(seed).spawn``."""
    children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
    return {name: np.random.default_rng(ss) for name, ss in zip(_STREAMS, children)}


# ----------------------------------------------------------------------------- MLP
class MLP:
    """ReLU multilayer perceptron with all parameters in one flat float64 vector.

    Layer l maps h_{l-1} (in_l,) to z_l = W_l h_{l-1} + b_l (out_l,), followed by ReLU on
    every layer but the last. [W_l | b_l] is stored as an (out_l, in_l + 1) view of
    ``params``; ``grad`` has the same layout, so Adam updates one contiguous array.

    Parameters
    ----------
    sizes : sequence of int
        (input, hidden..., output) widths.
    rng : np.random.Generator
        Draws the initial weights U(−1/√in, 1/√in) for W and b (PyTorch's nn.Linear default).

    Examples
    --------
    >>> net = MLP((3, 5, 2), np.random.default_rng(0))
    >>> net.n_params, net.forward(np.zeros((4, 3))).shape
    (32, (4, 2))
    """

    def __init__(self, sizes, rng):
        self.sizes = tuple(int(s) for s in sizes)
        if len(self.sizes) < 2 or min(self.sizes) < 1:
            raise ValueError(f"sizes must be >= 2 positive ints, got {sizes!r}")
        shapes = [(o, i + 1) for i, o in zip(self.sizes[:-1], self.sizes[1:])]
        self.n_params = sum(o * k for o, k in shapes)
        self.params = np.empty(self.n_params)
        self.grad = np.zeros(self.n_params)
        self.layers, self.grad_layers, off = [], [], 0
        for o, k in shapes:
            self.layers.append(self.params[off:off + o * k].reshape(o, k))
            self.grad_layers.append(self.grad[off:off + o * k].reshape(o, k))
            off += o * k
        for A in self.layers:
            bound = 1.0 / math.sqrt(A.shape[1] - 1)
            A[...] = rng.uniform(-bound, bound, size=A.shape)
        self._buffers = {}   # batch size -> buffers and views, allocated once
        self._last = None    # (input, plan) of the last forward: what backward reads

    def _plan(self, batch):
        """Preallocated buffers and views for batch size ``batch`` (built once, reused)."""
        if batch not in self._buffers:
            acts, fwd, bwd = [], [], []
            for h in self.sizes[1:-1]:
                buf = np.empty((h + 1, batch))
                buf[h] = 1.0          # constant row: multiplies the bias column b_l
                acts.append(buf)
            out = np.empty((self.sizes[-1], batch))
            for A, nxt in zip(self.layers[:-1], acts):
                fwd.append((A, nxt[:-1], nxt))
            for l in range(len(self.layers) - 1, 0, -1):
                h = self.sizes[l]
                # dL/d[h; 1]: the bias row is computed and ignored (full Aᵀ: a faster matmul)
                d = np.empty((h + 1, batch))
                bwd.append((self.grad_layers[l], acts[l - 1].T, self.layers[l].T, d, d[:-1],
                            acts[l - 1][:-1], np.empty((h, batch), dtype=bool)))
            self._buffers[batch] = (fwd, out, bwd)
        return self._buffers[batch]

    def forward_t(self, xa):
        """Transposed forward pass on augmented inputs; caches activations for backward_t.

        Parameters
        ----------
        xa : ndarray (in + 1, B)
            Inputs as columns with a last row of ones (C-contiguous).

        Returns
        -------
        ndarray (out, B)
            Network outputs; an internal buffer, overwritten by the next forward of size B.
        """
        plan = self._plan(xa.shape[1])
        h = xa
        for A, z, nxt in plan[0]:
            np.dot(A, h, out=z)               # z_l = [W_l | b_l] [h_{l-1}; 1]
            np.maximum(z, 0.0, out=z)         # h_l = relu(z_l)
            h = nxt
        out = plan[1]
        np.dot(self.layers[-1], h, out=out)   # linear output layer
        self._last = (xa, plan)
        return out

    def backward_t(self, dout):
        """Parameter gradient of a scalar loss L given dL/d(output), after forward_t.

        Parameters
        ----------
        dout : ndarray (out, B)
            dL/dy for each output column of the last forward_t.

        Returns
        -------
        ndarray (n_params,)
            dL/dparams in the layout of ``params`` (the internal ``grad`` buffer).
        """
        xa, plan = self._last
        g = dout                              # dL/dz_L = dL/dy (linear output)
        for grad_l, h_aug_T, A_T, d, d_h, h, dead in plan[2]:
            np.dot(g, h_aug_T, out=grad_l)    # dL/d[W_l | b_l] = dL/dz_l [h_{l-1}; 1]ᵀ
            np.dot(A_T, g, out=d)             # dL/d[h_{l-1}; 1] = [W_l | b_l]ᵀ dL/dz_l
            np.less_equal(h, 0.0, out=dead)
            np.copyto(d_h, 0.0, where=dead)   # dL/dz_{l-1} = dL/dh_{l-1} · 1[z > 0] (h > 0)
            g = d_h
        np.dot(g, xa.T, out=self.grad_layers[0])   # first layer: dL/d[W_1 | b_1]
        return self.grad

    def forward(self, x):
        """Outputs for a batch of inputs (rows); caches for ``backward``.

        Parameters
        ----------
        x : ndarray (B, in)

        Returns
        -------
        ndarray (B, out)
        """
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.sizes[0]:
            raise ValueError(f"x must have shape (B, {self.sizes[0]}), got {x.shape}")
        xa = np.ones((self.sizes[0] + 1, x.shape[0]))
        xa[:-1] = x.T
        return self.forward_t(xa).T.copy()

    def backward(self, dy):
        """dL/dparams (n_params,) given dL/dy (B, out) for the last ``forward``; a copy."""
        dy = np.asarray(dy, dtype=float)
        return self.backward_t(np.ascontiguousarray(dy.T)).copy()


# ---------------------------------------------------------------------------- Adam
class Adam:
    """Adam [9] updating a flat parameter vector in place, with explicit bias correction.

    m_t = β1 m + (1−β1) g,   v_t = β2 v + (1−β2) g²,
    θ ← θ − lr · m̂_t / (√v̂_t + ε),  m̂_t = m_t / (1−β1ᵗ),  v̂_t = v_t / (1−β2ᵗ).

    Computed with the unnormalised sums M_t = β1 M + g = m_t/(1−β1) and
    V_t = β2 V + g² = v_t/(1−β2) (exact since m_0 = v_0 = 0), so that
    m̂/(√v̂ + ε) = s1 · M / (√V + ε/s2) with s1 = (1−β1)/((1−β1ᵗ) s2),
    s2 = √((1−β2)/(1−β2ᵗ)): 10 passes over the arrays per step instead of 12.

    Every ``flush_every`` steps, entries of M, V with |value| < ``flush_threshold`` are
    set to 0. Parameters whose gradient is exactly 0 (dead ReLUs) have M decay by β1 per
    step into subnormal floats, where it stays (β1·min_subnormal rounds back to
    min_subnormal); x86 arithmetic on subnormals is slow and NumPy cannot enable
    flush-to-zero.

    Examples
    --------
    >>> p = np.array([1.0]); opt = Adam(p, lr=0.1); opt.step(np.array([2.0])); p.round(6)
    array([0.9])
    """

    def __init__(self, params, lr=1e-3, beta1=0.9, beta2=0.999, eps=1e-8,
                 flush_every=0, flush_threshold=1e-30):
        self.params = params
        self.lr, self.beta1, self.beta2, self.eps = lr, beta1, beta2, eps
        self.flush_every, self.flush_threshold = flush_every, flush_threshold
        self.M = np.zeros_like(params)     # m_t / (1 − β1)
        self.V = np.zeros_like(params)     # v_t / (1 − β2)
        self._tmp = np.empty_like(params)
        self._small = np.empty(params.shape, dtype=bool)
        self.t = 0
        self._b1t = 1.0   # β1ᵗ
        self._b2t = 1.0   # β2ᵗ

    @property
    def m(self):
        """First moment m_t (a copy)."""
        return (1.0 - self.beta1) * self.M

    @property
    def v(self):
        """Second moment v_t (a copy)."""
        return (1.0 - self.beta2) * self.V

    def step(self, grad):
        """One Adam update of ``params`` in place from ``grad`` (same shape)."""
        self.t += 1
        self._b1t *= self.beta1
        self._b2t *= self.beta2
        M, V, tmp = self.M, self.V, self._tmp
        M *= self.beta1
        M += grad                                       # M_t = β1 M + g
        np.multiply(grad, grad, out=tmp)
        V *= self.beta2
        V += tmp                                        # V_t = β2 V + g²
        s2 = math.sqrt((1.0 - self.beta2) / (1.0 - self._b2t))   # √v̂ = s2 √V
        s1 = self.lr * (1.0 - self.beta1) / ((1.0 - self._b1t) * s2)
        np.sqrt(V, out=tmp)
        tmp += self.eps / s2                            # (√v̂ + ε) / s2
        np.divide(M, tmp, out=tmp)
        tmp *= s1                                       # lr m̂ / (√v̂ + ε)
        self.params -= tmp
        if self.flush_every and self.t % self.flush_every == 0:
            self.flush()

    def flush(self):
        """Set entries of M and V with magnitude below ``flush_threshold`` to exactly 0."""
        for a in (self.M, self.V):
            np.abs(a, out=self._tmp)
            np.less(self._tmp, self.flush_threshold, out=self._small)
            np.copyto(a, 0.0, where=self._small)


# -------------------------------------------------------------------- replay buffer
class ReplayBuffer:
    """Fixed-capacity ring buffer of transitions (s, a, r, s', terminated) [7].

    Stored transposed, one column per transition, rows
    [s (d), 1, s' (d), 1, one-hot a (A), r, 1 − terminated], so that one ``np.take``
    gathers a batch whose row blocks are directly the network inputs (with the row of ones
    that applies the bias), the action mask and the bootstrap mask. Once full, the oldest
    slots are overwritten.

    Parameters
    ----------
    capacity, obs_dim, n_actions : int
    rng : np.random.Generator
        Source of the uniform sample indices.

    Examples
    --------
    >>> buf = ReplayBuffer(3, 1, 2, np.random.default_rng(0))
    >>> buf.add(np.arange(5.0)[:, None], np.zeros(5, int), np.arange(5.0),
    ...         np.arange(5.0)[:, None], np.zeros(5, bool))
    >>> buf.size, sorted(set(buf.sample(100)["reward"].tolist()))  # 0, 1 overwritten
    (3, [2.0, 3.0, 4.0])
    """

    _UNIFORM_CHUNK = 2048
    """Uniforms drawn per Generator call (one call per 64 batches of 32 instead of one each)."""

    def __init__(self, capacity, obs_dim, n_actions, rng):
        _check_int("capacity", capacity, low=1)
        self.capacity, self.obs_dim, self.n_actions, self.rng = capacity, obs_dim, n_actions, rng
        d = obs_dim
        self.s_rows = slice(0, d + 1)                 # [s; 1]
        self.s2_rows = slice(d + 1, 2 * d + 2)        # [s'; 1]
        self.a_rows = slice(2 * d + 2, 2 * d + 2 + n_actions)
        self.r_row = 2 * d + 2 + n_actions
        self.nd_row = self.r_row + 1                  # 1 − terminated
        self.data = np.zeros((self.nd_row + 1, capacity))
        self.data[d] = 1.0
        self.data[2 * d + 1] = 1.0
        self.size = 0    # filled slots
        self.pos = 0     # next slot to write
        self._blocks = {}
        self._u = np.empty(self._UNIFORM_CHUNK)
        self._upos = self._UNIFORM_CHUNK

    def add(self, obs, actions, rewards, next_obs, terminated):
        """Append n transitions (arrays with leading dimension n), wrapping around."""
        n = len(actions)
        if n == 0:
            return
        slots = (self.pos + np.arange(n)) % self.capacity
        if n > self.capacity:   # only the last `capacity` survive; write them once
            slots, keep = slots[-self.capacity:], slice(n - self.capacity, n)
        else:
            keep = slice(0, n)
        d = self.obs_dim
        self.data[:d, slots] = np.asarray(obs)[keep].T
        self.data[d + 1:2 * d + 1, slots] = np.asarray(next_obs)[keep].T
        self.data[self.a_rows, slots] = 0.0
        self.data[self.a_rows.start + np.asarray(actions)[keep], slots] = 1.0
        self.data[self.r_row, slots] = np.asarray(rewards)[keep]
        self.data[self.nd_row, slots] = 1.0 - np.asarray(terminated, dtype=float)[keep]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample_block(self, batch_size):
        """Uniform indices over filled slots -> internal (rows, batch) block (overwritten)."""
        blk = self._blocks.get(batch_size)
        if blk is None:
            blk = self._blocks[batch_size] = np.empty((self.data.shape[0], batch_size))
        if self._upos + batch_size > len(self._u):
            if batch_size > len(self._u):
                self._u = np.empty(batch_size * 64)
            self.rng.random(out=self._u)
            self._upos = 0
        u = self._u[self._upos:self._upos + batch_size]
        self._upos += batch_size
        idx = (u * self.size).astype(np.intp)       # floor(u·size): uniform on filled slots
        np.take(self.data, idx, axis=1, out=blk, mode="clip")
        return blk

    def _unpack(self, blk):
        d = self.obs_dim
        return {"obs": blk[:d].T.copy(), "action": blk[self.a_rows].argmax(axis=0),
                "reward": blk[self.r_row].copy(), "next_obs": blk[d + 1:2 * d + 1].T.copy(),
                "terminated": blk[self.nd_row] == 0.0}

    def sample(self, batch_size):
        """A batch as a dict of fresh arrays: obs, action, reward, next_obs, terminated."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer (size=0)")
        return self._unpack(self.sample_block(batch_size))

    def stored(self):
        """All filled slots, in slot order, as a dict like ``sample``."""
        return self._unpack(self.data[:, :self.size])


# ---------------------------------------------------------------------------- agent
def epsilon_at(episode, config):
    """ε of episode ``episode`` (0-based): linear eps_start -> eps_end over
    ``eps_decay_episodes`` episodes, then eps_end.

    Per episode, not per step, so one schedule suits both tasks: CartPole's early
    episodes are ~20 steps, Pendulum's always 200. Measured while choosing (seeds passing
    the issue-3 bar out of 10; ``python benchmarks.py --quality-bars`` remeasures the
    default), CartPole / Pendulum: 75 episodes 9 / 9; 100 episodes 8 / 10; per step over
    10k steps 9 / 8; over 20k steps 8 / 10.
    """
    if episode >= config.eps_decay_episodes:
        return config.eps_end
    frac = episode / config.eps_decay_episodes
    return config.eps_start + (config.eps_end - config.eps_start) * frac


class DQNAgent:
    """DQN [7] with a hard-synchronised target network [8] and (by default) the double-DQN
    target [11], trained by Adam [9] on a uniform replay buffer.

    Parameters
    ----------
    obs_dim, n_actions : int
    config : DQNConfig
        Network initialisation, exploration and replay sampling use Generators spawned from
        ``config.seed``.
    """

    def __init__(self, obs_dim, n_actions, config=None):
        config = DQNConfig() if config is None else config
        if not isinstance(config, DQNConfig):
            raise TypeError(f"config must be a DQNConfig, got {type(config).__name__}")
        _check_int("obs_dim", obs_dim, low=1)
        _check_int("n_actions", n_actions, low=1)
        self.obs_dim, self.n_actions, self.config = int(obs_dim), int(n_actions), config
        rngs = _rngs(config.seed)
        self.explore_rng = rngs["explore"]
        sizes = (self.obs_dim, *config.hidden, self.n_actions)
        self.online = MLP(sizes, rngs["init"])
        self.target = MLP(sizes, rngs["init"])   # its own draws are overwritten: Q⁻ = Q at t=0
        self.sync_target()
        self.optim = Adam(self.online.params, config.lr, config.adam_beta1, config.adam_beta2,
                          config.adam_eps, config.flush_every, config.flush_threshold)
        self.buffer = ReplayBuffer(config.buffer_size, self.obs_dim, self.n_actions,
                                   rngs["replay"])
        self.n_updates = 0
        self._x1 = np.ones((self.obs_dim + 1, 1))     # single-observation input column
        self._b = 0                                    # batch size of the TD buffers

    def sync_target(self):
        """Copy online weights into the target network Q⁻ [8]."""
        np.copyto(self.target.params, self.online.params)

    def q_values(self, obs):
        """Q(obs, ·) as a fresh (n_actions,) array."""
        return self._q1(obs).ravel().copy()

    def _q1(self, obs):
        try:
            self._x1[:-1, 0] = obs
        except (ValueError, TypeError):
            raise ValueError(f"obs must have shape ({self.obs_dim},), "
                             f"got shape {np.shape(obs)}") from None
        q = self.online.forward_t(self._x1)
        if not math.isfinite(q.item(0)):
            if not np.isfinite(np.asarray(obs, dtype=float)).all():
                raise ValueError(f"obs must be finite, got {obs!r}")
            raise FloatingPointError("Q-values are not finite: the weights have diverged")
        return q

    def greedy_action(self, obs):
        """argmax_a Q(obs, a) (int); obs of shape (obs_dim,)."""
        return int(self._q1(obs).argmax())

    def act(self, obs, epsilon):
        """ε-greedy action: uniform random with probability ``epsilon``, else greedy."""
        if self.explore_rng.random() < epsilon:
            return int(self.explore_rng.integers(self.n_actions))
        return self.greedy_action(obs)

    def update(self):
        """One gradient step on a uniformly sampled replay batch; returns the TD loss."""
        loss, grad = self.loss_and_grad(self.buffer.sample_block(self.config.batch_size))
        self.optim.step(grad)
        self.n_updates += 1
        if self.n_updates % self.config.target_update_every == 0:
            self.sync_target()                                   # target-network sync [8]
        return loss

    def loss_and_grad(self, blk):
        """Mean TD loss of a replay batch and its gradient w.r.t. the online parameters.

        Parameters
        ----------
        blk : ndarray (rows, B)
            A batch in the layout of ``ReplayBuffer.sample_block``.

        Returns
        -------
        loss : float
            (1/B) Σ ρ(δ_i), δ = Q(s, a) − y, ρ Huber [10] or δ²/2.
        grad : ndarray (n_params,)
            dloss/dparams (the online network's internal buffer).
        """
        cfg, buf = self.config, self.buffer
        b = blk.shape[1]
        if self._b != b:
            self._b = b
            self._y, self._qa, self._delta, self._c = (np.empty(b) for _ in range(4))
            self._arange = np.arange(b)
            self._qm, self._dq = np.empty((self.n_actions, b)), np.empty((self.n_actions, b))
        x2 = blk[buf.s2_rows]
        y = self._y
        if cfg.double_dqn:                                       # a* = argmax_a Q(s', a) [11]
            a_star = self.online.forward_t(x2).argmax(axis=0)
            np.copyto(y, self.target.forward_t(x2)[a_star, self._arange])   # Q⁻(s', a*)
        else:
            np.maximum.reduce(self.target.forward_t(x2), axis=0, out=y)    # max Q⁻(s', ·)
        # TD target [7]: y = r + γ (1 − terminated) max_a' Q⁻(s', a') (the max replaced
        # by Q⁻(s', a*) under double DQN). Truncated transitions were stored with
        # terminated = 0, so they bootstrap; terminated ones do not.
        y *= blk[buf.nd_row]
        y *= cfg.gamma
        y += blk[buf.r_row]
        q = self.online.forward_t(blk[buf.s_rows])               # (A, B) Q(s, ·), cached
        mask = blk[buf.a_rows]                                   # one-hot actions
        np.multiply(q, mask, out=self._qm)
        np.add.reduce(self._qm, axis=0, out=self._qa)            # Q(s, a)
        delta, c = self._delta, self._c
        np.subtract(self._qa, y, out=delta)                      # δ = Q(s, a) − y
        if cfg.loss == "huber":
            k = cfg.huber_delta
            np.maximum(delta, -k, out=c)
            np.minimum(c, k, out=c)                              # ρ'(δ) = clip(δ, −κ, κ)
            # ρ(δ) = c δ − c²/2 with c = clip(δ): δ²/2 inside, κ|δ| − κ²/2 outside
            loss = (np.dot(c, delta) - 0.5 * np.dot(c, c)) / b
        else:
            np.copyto(c, delta)                                  # (δ²/2)' = δ
            loss = 0.5 * np.dot(delta, delta) / b
        c *= 1.0 / b                                             # mean over the batch
        np.multiply(mask, c, out=self._dq)                       # only Q(s, a) gets gradient
        grad = self.online.backward_t(self._dq)                  # y is a constant (no grad)
        return float(loss), grad

    def save(self, path):
        """Write weights and config to ``path`` (.npz, no pickle)."""
        cfg = dataclasses.asdict(self.config)
        np.savez(path, online=self.online.params, target=self.target.params,
                 obs_dim=self.obs_dim, n_actions=self.n_actions,
                 config=np.array(json.dumps(cfg)))

    @classmethod
    def load(cls, path):
        """Agent with the weights and config written by ``save`` (empty replay, fresh Adam)."""
        with np.load(path, allow_pickle=False) as z:
            cfg = json.loads(str(z["config"]))
            cfg["hidden"] = tuple(cfg["hidden"])
            agent = cls(int(z["obs_dim"]), int(z["n_actions"]), DQNConfig(**cfg))
            np.copyto(agent.online.params, z["online"])
            np.copyto(agent.target.params, z["target"])
        return agent


# ------------------------------------------------------------------------- training
def env_dims(env):
    """(obs_dim, n_actions) from ``obs_dim``/``n_actions`` or Gymnasium's spaces."""
    if hasattr(env, "obs_dim") and hasattr(env, "n_actions"):
        return int(env.obs_dim), int(env.n_actions)
    try:
        shape = env.observation_space.shape
        n = env.action_space.n
    except AttributeError:
        raise TypeError(f"env must have obs_dim/n_actions or Gymnasium observation_space/"
                        f"action_space (Discrete), got {type(env).__name__}") from None
    if shape is None or len(shape) != 1:
        raise ValueError(f"env observation_space must be 1-D, got shape {shape}")
    return int(shape[0]), int(n)


def _episode_seed(rng):
    return int(rng.integers(2**31 - 1))


def rollout(env, policy, seed, max_steps=None):
    """One episode of `policy` (a callable obs -> action) from ``env.reset(seed=seed)``.

    Returns
    -------
    next_observations : ndarray (n, obs_dim), float64
        s_1..s_n, the observation after every step: the states a ``reward_fn`` sees, and
        the state trajectory of an expert demonstration (smmotil).
    total : float
        The true environment return.

    The episode stops at termination, truncation or after `max_steps` steps (None: no cap).
    """
    obs, _ = env.reset(seed=seed)
    total, nxt = 0.0, []
    while max_steps is None or len(nxt) < max_steps:
        obs, r, term, trunc, _ = env.step(policy(obs))
        total += float(r)
        nxt.append(np.array(obs, dtype=float))
        if term or trunc:
            break
    return np.array(nxt), total


def evaluate(agent, env, episodes, seed):
    """Greedy (ε = 0) returns of ``agent`` on ``env``.

    Parameters
    ----------
    agent : DQNAgent
    env : Gymnasium-style env
    episodes : int
    seed : int
        Root of the per-episode reset seeds.

    Returns
    -------
    ndarray (episodes,)
        True environment return of each episode (at most ``agent.config.max_steps`` steps).
    """
    _check_int("episodes", episodes, low=1)
    _check_int("seed", seed, low=0)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return np.array([rollout(env, agent.greedy_action, _episode_seed(rng), agent.config.max_steps)[1]
                     for _ in range(episodes)])


def _check_rewards(rewards, n):
    try:
        r = np.asarray(rewards, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"reward_fn must return {n} real rewards, got {rewards!r}") from None
    if r.shape != (n,):
        raise ValueError(f"reward_fn must return shape ({n},) for an episode of {n} steps, "
                         f"got shape {r.shape}")
    if not np.isfinite(r).all():
        raise ValueError(f"reward_fn returned non-finite rewards, got {r[~np.isfinite(r)][:5]}")
    return r


def train(env, config=None, episodes=300, reward_fn=None, eval_env=None):
    """Train a DQN on ``env``; the learner of paper Sec. 3.3 (rewards at episode end).

    Each step: ε-greedy action, env step, one update from replay every ``train_every``
    steps once ``learning_starts`` transitions are stored. At the episode's end its rewards
    are fixed (the env's, or ``reward_fn(next_observations)``), scaled by ``reward_scale``,
    and its transitions enter replay. So environment and imitation rewards share one code
    path. Episodes end on termination (no bootstrap), truncation by the env or at
    ``max_steps`` (bootstrap). Every ``eval_every`` episodes and at the last one, the greedy
    policy is evaluated on ``eval_episodes`` episodes of ``eval_env`` (default ``env``),
    always from the same start states (reset seeds drawn once from the "eval" stream);
    with ``keep_best`` the best-scoring weights are returned. The score is the mean true
    return without ``reward_fn`` and the mean imitation return with it, so no true reward
    reaches an imitating agent.

    Parameters
    ----------
    env : Gymnasium-style env with ``obs_dim``/``n_actions`` or Gymnasium spaces
    config : DQNConfig, optional
    episodes : int
    reward_fn : callable ((n, obs_dim) next observations s_1..s_n) -> (n,) rewards, optional
    eval_env : env, optional

    Returns
    -------
    history : dict of ndarray
        Per episode (length ``episodes``): "return" (true env return), "imitation_return"
        (sum of reward_fn rewards, NaN without reward_fn), "length", "loss" (mean TD loss
        of the episode's updates, NaN if none), "epsilon" (the episode's ε),
        "time_env", "time_act", "time_learn", "time_reward" (seconds). Per evaluation:
        "eval_episode" (1-based episode count), "eval_return" (mean true greedy return),
        "eval_score" (the keep-best criterion). "best_episode": 0-d, the weights returned.
    agent : DQNAgent
    """
    config = DQNConfig() if config is None else config
    if not isinstance(config, DQNConfig):
        raise TypeError(f"config must be a DQNConfig, got {type(config).__name__}")
    _check_int("episodes", episodes, low=1)
    if reward_fn is not None and not callable(reward_fn):
        raise TypeError(f"reward_fn must be callable or None, got {reward_fn!r}")
    obs_dim, n_actions = env_dims(env)
    eval_env = env if eval_env is None else eval_env
    agent = DQNAgent(obs_dim, n_actions, config)
    rngs = _rngs(config.seed)
    reset_rng = rngs["env_reset"]
    # The same start states at every evaluation (common random numbers): checkpoints are
    # compared on equal terms, not on how lucky their start states were.
    eval_seeds = [_episode_seed(rngs["eval"]) for _ in range(config.eval_episodes)]
    T = config.max_steps
    ep_obs = np.empty((T + 1, obs_dim))
    ep_act = np.empty(T, dtype=np.int64)
    ep_rew = np.empty(T)
    keys = ("return", "imitation_return", "length", "loss", "epsilon",
            "time_env", "time_act", "time_learn", "time_reward")
    hist = {k: np.full(episodes, np.nan) for k in keys}
    hist["length"] = np.zeros(episodes, dtype=np.int64)
    evals, best_score, best_params, best_ep = [], -np.inf, None, 0
    perf = time.perf_counter
    step_count = 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=_episode_seed(reset_rng))
        try:
            ep_obs[0] = obs
        except (ValueError, TypeError):
            raise ValueError(f"env observation must have shape ({obs_dim},), "
                             f"got shape {np.shape(obs)}") from None
        eps = epsilon_at(ep, config)
        hist["epsilon"][ep] = eps
        t_env = t_act = t_learn = 0.0
        losses, terminated, n = 0.0, False, 0
        n_loss = 0
        for t in range(T):
            t0 = perf()
            a = agent.act(ep_obs[t], eps)
            t1 = perf()
            obs, r, terminated, truncated, _ = env.step(a)
            t2 = perf()
            try:
                ep_obs[t + 1] = obs            # advance the observation: s_{t+1}
            except (ValueError, TypeError):
                raise ValueError(f"env observation must have shape ({obs_dim},), "
                                 f"got shape {np.shape(obs)}") from None
            ep_act[t], ep_rew[t] = a, r
            step_count += 1
            n = t + 1
            if agent.buffer.size >= max(config.learning_starts, config.batch_size) \
                    and step_count % config.train_every == 0:
                losses += agent.update()
                n_loss += 1
                t_learn += perf() - t2
            t_act += t1 - t0
            t_env += t2 - t1
            if terminated or truncated:
                break
        next_obs = ep_obs[1:n + 1]
        if not np.isfinite(ep_obs[:n + 1]).all():
            raise ValueError(f"env returned non-finite observations in episode {ep}")
        t_reward = 0.0
        if reward_fn is not None:
            t0 = perf()
            rewards = _check_rewards(reward_fn(next_obs.copy()), n)
            t_reward = perf() - t0
            hist["imitation_return"][ep] = rewards.sum()
        else:
            rewards = ep_rew[:n]
        done = np.zeros(n, dtype=bool)
        done[n - 1] = bool(terminated)   # only a real termination stops the bootstrap
        t0 = perf()
        agent.buffer.add(ep_obs[:n], ep_act[:n], rewards * config.reward_scale, next_obs, done)
        t_learn += perf() - t0
        hist["return"][ep] = ep_rew[:n].sum()
        hist["length"][ep] = n
        hist["loss"][ep] = losses / n_loss if n_loss else np.nan
        hist["time_env"][ep], hist["time_act"][ep] = t_env, t_act
        hist["time_learn"][ep], hist["time_reward"][ep] = t_learn, t_reward
        if config.eval_every and ((ep + 1) % config.eval_every == 0 or ep == episodes - 1):
            rets, score = [], []
            for seed in eval_seeds:
                nxt, g = rollout(eval_env, agent.greedy_action, seed, T)
                rets.append(g)
                if reward_fn is not None:
                    score.append(_check_rewards(reward_fn(nxt), len(nxt)).sum())
            s = float(np.mean(score if reward_fn is not None else rets))
            evals.append((ep + 1, float(np.mean(rets)), s))
            if s >= best_score:          # ties -> the later, longer-trained weights
                best_score, best_params, best_ep = s, agent.online.params.copy(), ep + 1
    if config.keep_best and best_params is not None:
        np.copyto(agent.online.params, best_params)
        agent.sync_target()
    ev = np.array(evals, dtype=float).reshape(-1, 3)
    hist["eval_episode"] = ev[:, 0].astype(np.int64)
    hist["eval_return"], hist["eval_score"] = ev[:, 1], ev[:, 2]
    kept = config.keep_best and best_params is not None
    hist["best_episode"] = np.array(best_ep if kept else episodes)
    return hist, agent


if __name__ == "__main__":
    import envs
    h, ag = train(envs.CartPole(), DQNConfig(seed=0), episodes=300)
    print("greedy mean return:", evaluate(ag, envs.CartPole(), 10, seed=123).mean())
