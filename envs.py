"""Pendulum and CartPole with pole length and mass as honest parameters, matching Gymnasium.

The paper [1] trains experts and agents on Pendulum and CartPole whose length and mass vary.
Both are written out in plain Python (``math`` on floats, one NumPy array per step) so every
equation is visible; Gymnasium [13] (successor of OpenAI Gym [12]) is only a test oracle.

Paper map
    Sec. 4, "Pendulum-v0"        -> ``Pendulum(version="v0")`` (default "v1": Gymnasium's)
    Sec. 4, "CartPole-v0"        -> ``CartPole`` (physics of [14]; v0 = 200-step limit)
    Table 1, agent and experts   -> ``PAPER_EXPERTS``, ``expert_params``
    App. Table 2, max steps 200  -> ``max_steps=200`` (both constructors)

Notation: θ angle from upright (rad), θ̇ its rate (rad/s), u torque (N m), F force (N), x cart
position (m), l length (m; CartPole: HALF the pole), m, m_c, m_p masses (kg), g (m/s²).

Use as Gymnasium: ``env = make("CartPole"); obs, info = env.reset(seed=0)``, then
``obs, reward, terminated, truncated, info = env.step(env.action_space.sample())``.
Test: ``python -m pytest -q --doctest-modules test_smmotil.py envs.py``.

References (numbered as in the README): [1] Sebag, Cohen, Deisenroth, On combining expert
demonstrations in imitation learning via optimal transport, arXiv:2307.10810. [12] Brockman
et al., OpenAI Gym, arXiv:1606.01540. [13] Towers et al., Gymnasium, arXiv:2407.17032.
[14] Barto, Sutton, Anderson, IEEE Trans. SMC 13(5):834-846, 1983.
"""

import math
import numbers
import operator
from types import MappingProxyType

import numpy as np

PENDULUM_VERSIONS = ("v0", "v1")
"""Pendulum integrator orders: "v0" of gym <= 0.20 [12] (the paper's), "v1" of Gymnasium [13]."""

PAPER_EXPERTS = MappingProxyType({
    "Pendulum": MappingProxyType({
        "agent": MappingProxyType({"length": 1.0, "mass": 1.0}),
        "experts": MappingProxyType({"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                                     "mass": (0.1, 0.6, 1.2, 1.8, 2.0)})}),
    "CartPole": MappingProxyType({
        "agent": MappingProxyType({"length": 0.5, "masscart": 1.0}),
        "experts": MappingProxyType({"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                                     "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)})}),
})
"""Paper Table 1: agent parameters and five expert values per varied parameter (see
``expert_params``); CartPole ``length`` is the HALF pole length, ``masscart`` the cart's."""


# ---- Input checks: an error names the argument, what was expected and what was given ----
def _is_real(value):
    """True for int/float and NumPy real scalars, False for bools and everything else."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _positive_finite(name, value, unit):
    """Return ``float(value)`` after checking it is a finite number > 0."""
    if not _is_real(value):
        raise TypeError(f"{name} must be a finite positive number ({unit}), "
                        f"got {value!r} of type {type(value).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number ({unit}), got {value!r}")
    return float(value)


def _integer(name, value, low):
    """Return ``int(value)`` after checking it is an integer >= ``low`` (bools rejected)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= {low}, "
                        f"got {value!r} of type {type(value).__name__}")
    if value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _finite_floats(name, value, labels=None):
    """``value`` as a tuple of finite floats, one per name in ``labels`` (else non-empty)."""
    what = (f"{name} must be a {'non-empty' if labels is None else f'length-{len(labels)}'}"
            f" sequence of finite numbers")
    items = value.tolist() if isinstance(value, np.ndarray) else value
    if isinstance(items, (str, bytes)) or not hasattr(items, "__len__"):
        raise TypeError(f"{what}, got {value!r} of type {type(value).__name__}")
    labels = labels or [f"{name}[{i}]" for i in range(len(items))]
    if len(items) != len(labels) or not items:
        raise ValueError(f"{what}, got {len(items)} values: {value!r}")
    for label, item in zip(labels, items):
        if not _is_real(item):
            raise TypeError(f"{what}, got {label}={item!r} of type {type(item).__name__}")
        if not math.isfinite(item):
            raise ValueError(f"{what}, got {label}={item!r}")
    return tuple(float(item) for item in items)


def _checked_action(action, n):
    """``action`` as an int in ``range(n)``; bools and floats (``1.0``) are rejected."""
    try:
        index = operator.index(action)      # Python's integer test (np.bool_ fails it)
    except TypeError:
        index = None
    if index is None or isinstance(action, bool):
        raise TypeError(f"action must be an integer in range({n}), "
                        f"got {action!r} of type {type(action).__name__}")
    if not 0 <= index < n:
        raise ValueError(f"action must be an integer in range({n}), got {action!r}")
    return index


# ---- Spaces: numpy-only versions of Gymnasium's Discrete and Box ----
class Discrete:
    """The actions {0, 1, ..., n-1}, as Gymnasium's ``spaces.Discrete(n)``. ``sample`` draws
    from the space's own Generator: OS entropy until ``seed(seed)``, then Gymnasium's samples
    for that seed (``env.reset(seed=...)`` does not seed it, as in Gymnasium).

    >>> space = Discrete(5)
    >>> space.seed(0), [space.sample() for _ in range(6)], space.contains(5)
    (0, [4, 3, 2, 1, 1, 0], False)
    """

    def __init__(self, n):
        self.n, self.np_random = n, np.random.default_rng()

    def seed(self, seed=None):
        """Re-seed ``sample`` with ``np.random.default_rng(seed)``; return ``seed``."""
        self.np_random = np.random.default_rng(None if seed is None else _integer("seed", seed, 0))
        return seed

    def sample(self):
        """A uniformly drawn action in ``range(n)``, as a Python int."""
        return int(self.np_random.integers(self.n))

    def contains(self, x):
        """True if ``step`` accepts ``x`` (a Python or NumPy integer in ``range(n)``)."""
        try:
            _checked_action(x, self.n)
        except (TypeError, ValueError):
            return False
        return True


class Box:
    """The box ``low <= x <= high`` of float64 vectors, as Gymnasium's ``spaces.Box`` (whose
    classic-control observations are float32 with the same bounds); no ``sample``."""

    def __init__(self, low, high):
        self.low, self.high = np.array(low, dtype=float), np.array(high, dtype=float)
        self.shape, self.dtype = self.high.shape, self.high.dtype

    def contains(self, x):
        """True if ``x`` has this shape and lies in the box."""
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all((self.low <= x) & (x <= self.high)))


# ---- Shared by both tasks: clip, read-only parameters, episode bookkeeping ----
def _clip(x, low, high):
    """``np.clip(x, low, high)`` for one Python float."""
    return low if x < low else high if x > high else x


def _parameter(name, doc):
    """Read-only attribute over ``_name``: parameters are fixed once the env is built."""
    def refuse(self, value):
        cls = type(self).__name__
        raise AttributeError(f"{cls}.{name} is read-only (tried to assign {value!r}); "
                             f"construct a new env, e.g. make({cls!r}, {name}={value!r})")
    return property(operator.attrgetter("_" + name), refuse, doc=doc)


class _Env:
    """Seeding, step counter, truncation and end-of-episode guard. A subclass gives the
    physics: ``_transition(state, action) -> (state, reward, terminated)``, ``_observe``."""

    max_steps = _parameter("max_steps", "Truncation horizon (steps).")
    elapsed_steps = property(operator.attrgetter("_elapsed"), doc="Steps in this episode.")
    np_random = property(operator.attrgetter("_rng"), doc="The env's own Generator or None.")
    n_actions = property(operator.attrgetter("action_space.n"), doc="``action_space.n``.")
    obs_dim = property(lambda self: self.observation_space.shape[0], doc="Observation length.")

    def __init__(self, **params):
        self._parameters = tuple(params)         # constructor order, for repr
        for name, value in params.items():
            setattr(self, "_" + name, value)
        self._rng = None                         # created on the first reset, as in Gymnasium
        self._state, self._elapsed, self._ended = None, 0, "before reset()"

    def _start(self, state):
        self._state, self._elapsed, self._ended = state, 0, None   # None: episode running

    def reset(self, seed=None):
        """Start from ``state ~ U(-RESET_HIGH, RESET_HIGH)``, return ``(obs, {})``; an int ``seed``
        re-seeds the env's Generator as Gymnasium's reset does, None continues it."""
        if seed is not None:        # np.random.default_rng(seed) is what Gymnasium builds
            self._rng = np.random.default_rng(_integer("seed", seed, 0))
        elif self._rng is None:
            self._rng = np.random.default_rng()
        draw = self._rng.uniform(-self.RESET_HIGH, self.RESET_HIGH, size=len(self.STATE_NAMES))
        self._start(tuple(draw.tolist()))
        return self._observe(self._state), {}

    def step(self, action):
        """One time step: ``(obs, reward, terminated, truncated, info)``; ``truncated`` on step
        ``max_steps`` (Gymnasium's TimeLimit). After either flag, ``step`` raises RuntimeError
        (Gymnasium only warns) until ``reset`` or a ``state`` assignment."""
        action = _checked_action(action, self.action_space.n)
        if self._ended is not None:
            raise RuntimeError(f"step(action={action!r}) called {self._ended}; call "
                               f"reset(seed=...) or assign env.state to start an episode")
        self._state, reward, terminated = self._transition(self._state, action)
        self._elapsed += 1
        truncated = self._elapsed >= self._max_steps
        if terminated or truncated:
            how = "terminated" if terminated else "truncated"
            self._ended = f"after the episode ended ({how} at step {self._elapsed})"
        return self._observe(self._state), reward, terminated, truncated, {}

    @property
    def state(self):
        """Tuple of floats named by ``STATE_NAMES``; assigning one starts a new episode."""
        return self._state

    @state.setter
    def state(self, value):
        self._start(_finite_floats(f"{type(self).__name__}.state", value, self.STATE_NAMES))

    def __repr__(self):
        args = ", ".join(f"{name}={getattr(self, name)!r}" for name in self._parameters)
        return f"{type(self).__name__}({args})"


class Pendulum(_Env):
    r"""Inverted-pendulum swing-up with length and mass, discretised torques ([12], [13]).

    A uniform rod of mass m and length l hangs from a frictionless pivot; a torque u at the
    pivot must swing it up and hold it upright. θ = 0 is upright (the goal), θ = ±π hangs
    down; θ and u are counter-clockwise. ``state = (θ, θ̇)``, θ never wrapped.

    Observation (float64, shape (3,); Gymnasium: float32), bounds of ``observation_space``:
        0  cos θ  --     [-1, 1]
        1  sin θ  --     [-1, 1]
        2  θ̇      rad/s  [-8, 8]
    Actions: ``Discrete(len(torques))``, action i applies u = clip(torques[i], -2, 2) N m
    (Gymnasium's torque is continuous; discretised here for the paper's DQN).
    Dynamics: inertia m l²/3 about the pivot, gravity torque (m g l/2) sin θ, so

    .. math:: \ddot\theta = \frac{3g}{2l}\sin\theta + \frac{3}{m l^2}\,u

    (the mass only scales the torque term); semi-implicit Euler, dt = 0.05 s, |θ̇| <= 8:
    "v1" (Gymnasium Pendulum-v1): θ̇' = clip(θ̇ + θ̈ dt, -8, 8), θ' = θ + θ̇' dt;
    "v0" (gym <= 0.20 Pendulum-v0, the paper's): θ̇* = θ̇ + θ̈ dt, θ' = θ + θ̇* dt,
    θ̇' = clip(θ̇*, -8, 8). They differ only where the clip acts (short, light experts).
    Reward: -(wrap(θ)² + 0.1 θ̇² + 0.001 u²) on the PRE-step state, wrap(θ) = ((θ + π) mod
    2π) - π (floored), in [-(π² + 6.4 + 0.004), 0] = [-16.2736044, 0].
    Start: θ ~ U(-π, π), θ̇ ~ U(-1, 1). End: never terminated; truncated at ``max_steps``.

    Parameters (read-only; ``gravity_coefficient``, ``torque_coefficient`` follow them)
        length, mass : float, default 1.0 -- rod length l (m) and mass m (kg). Paper:
            experts l = 0.3, 0.5, 1.2, 1.5, 1.7 or m = 0.1, 0.6, 1.2, 1.8, 2.0.
        gravity : float, default 10.0 -- g (m/s²); Gymnasium's 10.0, not 9.81.
        torques : sequence of float, default (-2.0, -1.0, 0.0, 1.0, 2.0) -- N m per action.
        max_steps : int, default 200 -- truncation horizon (paper Table 2: 200).
        version : {"v1", "v0"}, default "v1" -- integrator order, see Dynamics.

    >>> env = Pendulum(length=0.5, version="v0")
    >>> env.reset(seed=0)[0].shape, env.action_space.n, env.observation_space.high.tolist()
    ((3,), 5, [1.0, 1.0, 8.0])
    >>> env.state = (math.pi, 0.0)                  # hanging down, at rest
    >>> round(env.step(4)[1], 7)                    # the reward of u = +2 N m
    -9.8736044
    """

    dt = 0.05                   # integration step (s)
    max_speed = 8.0             # speed clip |θ̇| <= 8 (rad/s)
    max_torque = 2.0            # actuator limit |u| <= 2 (N m)
    speed_cost = 0.1            # weight of θ̇² in the cost
    torque_cost = 0.001         # weight of u² in the cost
    STATE_NAMES = ("theta", "theta_dot")
    RESET_HIGH = np.array([math.pi, 1.0])     # θ ~ U(-π, π) rad, θ̇ ~ U(-1, 1) rad/s
    length = _parameter("length", "Rod length l (m).")
    mass = _parameter("mass", "Rod mass m (kg).")
    gravity = _parameter("gravity", "Gravitational acceleration g (m/s²).")
    torques = _parameter("torques", "Torque of each action (N m), before the ±2 clip.")
    version = _parameter("version", 'Integrator order, "v0" or "v1".')

    def __init__(self, length=1.0, mass=1.0, gravity=10.0,
                 torques=(-2.0, -1.0, 0.0, 1.0, 2.0), max_steps=200, version="v1"):
        if not isinstance(version, str) or version not in PENDULUM_VERSIONS:
            raise ValueError(f"version must be one of {PENDULUM_VERSIONS}, got {version!r}")
        super().__init__(length=_positive_finite("length", length, "rod length in m"),
                         mass=_positive_finite("mass", mass, "rod mass in kg"),
                         gravity=_positive_finite("gravity", gravity, "m/s^2"),
                         torques=_finite_floats("torques", torques),
                         max_steps=_integer("max_steps", max_steps, 1), version=version)
        self.action_space = Discrete(len(self._torques))
        self.observation_space = Box([-1.0, -1.0, -self.max_speed], [1.0, 1.0, self.max_speed])

    @property
    def gravity_coefficient(self):
        """3g/(2l) (1/s²): θ̈ per unit sin θ."""
        return 3.0 * self._gravity / (2.0 * self._length)

    @property
    def torque_coefficient(self):
        """3/(m l²) (1/(kg m²)): θ̈ per N m, the inverse of the rod's inertia m l²/3."""
        return 3.0 / (self._mass * self._length**2)

    def _transition(self, state, action):
        theta, theta_dot = state
        u = _clip(self._torques[action], -self.max_torque, self.max_torque)
        wrapped = (theta + math.pi) % (2.0 * math.pi) - math.pi          # in [-π, π)
        # squares as products, like NumPy's x**2 in Gymnasium: pow can be 1 ulp off
        cost = (wrapped * wrapped + self.speed_cost * (theta_dot * theta_dot)
                + self.torque_cost * (u * u))
        theta_acc = self.gravity_coefficient * math.sin(theta) + self.torque_coefficient * u
        free_theta_dot = theta_dot + theta_acc * self.dt                  # before the clip
        new_theta_dot = _clip(free_theta_dot, -self.max_speed, self.max_speed)
        # v1 moves the angle with the clipped speed, v0 (old gym) with the unclipped one
        new_theta = theta + (free_theta_dot if self._version == "v0" else new_theta_dot) * self.dt
        return (new_theta, new_theta_dot), -cost, False

    @staticmethod
    def _observe(state):
        theta, theta_dot = state
        return np.array((math.cos(theta), math.sin(theta), theta_dot))


class CartPole(_Env):
    r"""Cart-pole balancing (Barto, Sutton & Anderson [14]; Gym/Gymnasium CartPole [12, 13]).

    A pole is hinged on a cart moving on a frictionless track; pushing the cart left or
    right must keep the pole upright and the cart on the track. θ = 0 is upright, positive
    θ leans towards +x.

    Observation = ``state`` (float64, shape (4,); Gymnasium: float32); ``observation_space``
    bounds are twice the termination limits, as Gymnasium's:
        0  cart position x  m      ±4.8    (terminated beyond ±2.4)
        1  cart velocity ẋ  m/s    ±inf
        2  pole angle θ     rad    ±0.419  (terminated beyond ±0.2094 = 12°)
        3  pole rate θ̇      rad/s  ±inf
    Actions: ``Discrete(2)``, 0 pushes the cart with F = -10 N, 1 with F = +10 N.
    Dynamics, with l the HALF pole length, M = m_c + m_p (``total_mass``) and m_p l
    (``polemass_length``), both computed from the parameters on every step:

    .. math::

        t = \frac{F + m_p l \dot\theta^2 \sin\theta}{M}, \quad
        \ddot\theta = \frac{g\sin\theta - t\cos\theta}{l\,(4/3 - m_p\cos^2\theta / M)},
        \quad \ddot x = t - \frac{m_p l\,\ddot\theta\cos\theta}{M};

    explicit Euler, tau = 0.02 s, positions with the OLD velocities: x += tau ẋ,
    ẋ += tau ẍ, θ += tau θ̇, θ̇ += tau θ̈.
    Reward: 1.0 on every step, the terminating one included (return = episode length).
    Start: (x, ẋ, θ, θ̇) ~ U(-0.05, 0.05)⁴. End: terminated when |x| > 2.4 or |θ| > 12°
    (strict, new state); truncated at ``max_steps`` (CartPole-v0, the paper's: 200).

    Parameters (read-only)
        length : float, default 0.5 -- HALF the pole length l (m), pivot to centre of mass
            (Gymnasium's ``length``). Paper: agent 0.5, experts 0.1, 0.3, 1.2, 1.5, 2.0.
        masscart, masspole : float, default 1.0, 0.1 -- cart mass m_c, pole mass m_p (kg).
            Paper m_c: agent 1, experts 0.001, 0.5, 2.1, 5.0, 8.0.
        gravity : float, default 9.8 -- g (m/s²).
        max_steps : int, default 200 -- truncation horizon (paper Table 2, CartPole-v0).

    Gymnasium's ``CartPoleEnv`` caches ``total_mass`` and ``polemass_length`` in ``__init__``,
    so assigning its ``masscart`` later changes nothing. With ``masscart=0.001`` (a paper
    expert) one push from rest changes θ̇ by 11.5 rad/s; from rest every episode ends at step 2.

    >>> env = CartPole(masscart=0.001)
    >>> env.state = (0.0, 0.0, 0.0, 0.0)
    >>> env.step(1)[1:3], env.elapsed_steps, round(env.state[3], 1)   # reward, terminated
    ((1.0, False), 1, -11.5)
    """

    tau = 0.02                                          # integration step (s)
    force_mag = 10.0                                    # |F| of a push (N)
    x_threshold = 2.4                                   # terminated when |x| > 2.4 (m)
    theta_threshold_radians = 12 * 2 * math.pi / 360    # terminated when |θ| > 12° (rad)
    STATE_NAMES = ("x", "x_dot", "theta", "theta_dot")
    RESET_HIGH = 0.05           # each of (x, ẋ, θ, θ̇) ~ U(-0.05, 0.05), as Gymnasium draws it
    length = _parameter("length", "HALF the pole length l (m).")
    masscart = _parameter("masscart", "Cart mass m_c (kg).")
    masspole = _parameter("masspole", "Pole mass m_p (kg).")
    gravity = _parameter("gravity", "Gravitational acceleration g (m/s²).")

    def __init__(self, length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, max_steps=200):
        super().__init__(length=_positive_finite("length", length, "HALF pole length in m"),
                         masscart=_positive_finite("masscart", masscart, "cart mass in kg"),
                         masspole=_positive_finite("masspole", masspole, "pole mass in kg"),
                         gravity=_positive_finite("gravity", gravity, "m/s^2"),
                         max_steps=_integer("max_steps", max_steps, 1))
        self.action_space = Discrete(2)
        high = [2 * self.x_threshold, math.inf, 2 * self.theta_threshold_radians, math.inf]
        self.observation_space = Box(-np.array(high), high)

    @property
    def total_mass(self):
        """M = m_c + m_p (kg)."""
        return self._masspole + self._masscart

    @property
    def polemass_length(self):
        """m_p l (kg m)."""
        return self._masspole * self._length

    def _transition(self, state, action):
        x, x_dot, theta, theta_dot = state
        force = self.force_mag if action == 1 else -self.force_mag
        total_mass, polemass_length = self.total_mass, self.polemass_length
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        temp = (force + polemass_length * (theta_dot * theta_dot) * sin_t) / total_mass
        theta_acc = (self._gravity * sin_t - cos_t * temp) / (   # squares as in Pendulum
            self._length * (4.0 / 3.0 - self._masspole * (cos_t * cos_t) / total_mass))
        x_acc = temp - polemass_length * theta_acc * cos_t / total_mass
        # explicit Euler: every position moves with its pre-step velocity
        x, x_dot = x + self.tau * x_dot, x_dot + self.tau * x_acc
        theta, theta_dot = theta + self.tau * theta_dot, theta_dot + self.tau * theta_acc
        terminated = abs(x) > self.x_threshold or abs(theta) > self.theta_threshold_radians
        return (x, x_dot, theta, theta_dot), 1.0, terminated

    @staticmethod
    def _observe(state):
        return np.array(state)


# ---- Construction by name, and the paper's experts ----
def make(name, **params):
    """``Pendulum`` or ``CartPole`` by name, built with constructor keywords ``params``.

    >>> make("CartPole", **PAPER_EXPERTS["CartPole"]["agent"])
    CartPole(length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, max_steps=200)
    """
    classes = {"Pendulum": Pendulum, "CartPole": CartPole}
    if not isinstance(name, str) or name not in classes:
        raise ValueError(f"name must be one of {tuple(classes)}, got {name!r}")
    return classes[name](**params)


def expert_params(name, varied):
    """Constructor kwargs of the five Table 1 experts of ``name`` varying ``varied`` ("length"
    or "mass" / "masscart"): the agent's dict with that key replaced, in Table 1's order.

    >>> expert_params("Pendulum", "mass")[0]
    {'length': 1.0, 'mass': 0.1}
    """
    if not isinstance(name, str) or name not in PAPER_EXPERTS:
        raise ValueError(f"name must be one of {tuple(PAPER_EXPERTS)}, got {name!r}")
    table = PAPER_EXPERTS[name]
    if not isinstance(varied, str) or varied not in table["experts"]:
        raise ValueError(f"varied must be one of {tuple(table['experts'])} for {name}, "
                         f"got {varied!r}")
    return tuple({**table["agent"], varied: value} for value in table["experts"][varied])
