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

Use: ``env = make("CartPole"); obs, info = env.reset(seed=0)``, then ``env.step(action)``; with
Gymnasium installed, ``gymnasium.make("envs:smmotil/CartPole-v1", length=1.2)`` builds a real
``gymnasium.Env`` (ids in ``GYMNASIUM_IDS``), whichever of the two was imported first; importing
this file never imports Gymnasium.
Test: ``python -m pytest tests/test_envs.py envs.py``. References (numbered as in the README):
[1] Sebag, Cohen, Deisenroth, arXiv:2307.10810. [12] Brockman et al., OpenAI Gym,
arXiv:1606.01540. [13] Towers et al., Gymnasium, arXiv:2407.17032. [14] Barto, Sutton,
Anderson, IEEE Trans. SMC 13(5):834-846, 1983.
"""

import difflib
import importlib.util
import inspect
import math
import numbers
import operator
import sys
import warnings

import numpy as np

PAPER_TORQUES = (-2.0, -1.0, 0.0, 1.0, 2.0)
"""Pendulum's discrete torques (N m), one per action: the paper's discretisation for the DQN."""

PENDULUM_VERSIONS = ("v0", "v1")
"""Pendulum integrator orders: "v0" of gym <= 0.20 [12] (the paper's), "v1" of Gymnasium [13]."""

PAPER_EXPERTS = {
    "Pendulum": {"agent": {"length": 1.0, "mass": 1.0},
                 "experts": {"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                             "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}},
    "CartPole": {"agent": {"length": 0.5, "masscart": 1.0},
                 "experts": {"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                             "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}},
}
"""Paper Table 1: agent parameters and five expert values per varied parameter (see
``expert_params``); CartPole ``length`` is the HALF pole length, ``masscart`` the cart's."""


# ---- Input checks: an error names the argument, what was expected and what was given ----
def _finite(name, value, minimum, what):
    """Return ``float(value)`` after checking it is a finite real number (int, float or NumPy;
    not bool) > ``minimum`` (None: any)."""
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be {what}, got {value!r} of type {type(value).__name__}")
    if not math.isfinite(value) or (minimum is not None and value <= minimum):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return float(value)


def _check_int(name, value, minimum):
    """Return ``int(value)`` after checking it is an integer >= ``minimum`` (bools refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= {minimum}, "
                        f"got {value!r} of type {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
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
    return tuple(_finite(label, item, None, "a finite number")
                 for label, item in zip(labels, items))


def _checked_action(action, n, start=0):
    """``action`` as an int in ``range(start, start + n)``, by Gymnasium's ``Discrete.contains``
    rule: a Python int (``True`` is 1, as in Python), a NumPy integer scalar or 0-d array."""
    integer = isinstance(action, int) or (isinstance(action, (np.generic, np.ndarray))
                                          and action.shape == ()
                                          and np.issubdtype(action.dtype, np.integer))
    if not integer:
        raise TypeError(f"action must be an integer in {range(start, start + n)}, "
                        f"got {action!r} of type {type(action).__name__}")
    if not start <= action < start + n:
        raise ValueError(f"action must be an integer in {range(start, start + n)}, "
                         f"got {action!r}")
    return operator.index(action)


def _checked_torque(action, bound):
    """``action`` as a Python float, if it is a shape-(1,) array-like of real numbers in
    ``[-bound, bound]`` (what the continuous ``action_space`` contains; float32 kept exact)."""
    x = np.asarray(action)
    what = f"action must be a shape-(1,) array of one torque in [{-bound}, {bound}] (N m)"
    if x.dtype.kind not in "iuf":
        raise TypeError(f"{what}, got {action!r} of type {type(action).__name__}")
    if x.shape != (1,) or not -bound <= x[0] <= bound:
        raise ValueError(f"{what}, got {action!r}")
    return float(x[0])


def _check_derived(env, derived):
    """Refuse parameters whose derived quantities overflow or vanish in float64: ``derived``
    maps a property of ``env`` to the arguments it is computed from."""
    for quantity, args in derived.items():
        try:
            value = getattr(env, quantity)
        except ZeroDivisionError:   # a product of the parameters underflowed to 0
            value = math.inf
        if not math.isfinite(value) or value == 0.0:
            given = ", ".join(f"{arg}={getattr(env, arg)!r}" for arg in args)
            raise ValueError(f"{given} give {quantity} = {value!r}; expected parameters whose "
                             f"{quantity} is a finite non-zero float64")


def _generator(seed):
    """``(np.random.default_rng(seed), seed)``; ``seed=None`` takes an OS-entropy seed and
    returns it, as Gymnasium's ``seeding.np_random`` does."""
    sequence = np.random.SeedSequence(None if seed is None else _check_int("seed", seed, 0))
    return np.random.Generator(np.random.PCG64(sequence)), sequence.entropy


# ---- Spaces: numpy-only versions of Gymnasium's Discrete and Box ----
class _Space:
    """What both spaces share: their own Generator for ``sample``, re-seeded by ``seed``."""
    def __init__(self, shape, dtype):
        self.shape, self.dtype = shape, np.dtype(dtype)
        self.np_random = _generator(None)[0]

    def seed(self, seed=None):
        """Re-seed ``sample`` with ``np.random.default_rng(seed)``; return the seed used (for
        None, one drawn from OS entropy). ``env.reset(seed=...)`` does not seed a space."""
        self.np_random, used = _generator(seed)
        return used


class Discrete(_Space):
    """The actions {start, ..., start + n - 1}, as Gymnasium's ``spaces.Discrete(n, start=0)``;
    ``sample`` gives Gymnasium's samples for the same ``seed``, as Python ints.

    >>> space = Discrete(5)
    >>> space.seed(0), [space.sample() for _ in range(6)], space.contains(5), space
    (0, [4, 3, 2, 1, 1, 0], False, Discrete(5))
    """

    def __init__(self, n, start=0):
        self.n, self.start = _check_int("n", n, 1), _check_int("start", start, -sys.maxsize)
        super().__init__((), np.int64)

    def sample(self):
        """A uniformly drawn element, as a Python int."""
        return self.start + int(self.np_random.integers(self.n))

    def contains(self, x):
        """True if ``x`` is an integer (``step``'s rule: ``True`` counts as 1) in the space."""
        try:
            _checked_action(x, self.n, self.start)
        except (TypeError, ValueError):
            return False
        return True

    def __eq__(self, other):
        return isinstance(other, Discrete) and (self.n, self.start) == (other.n, other.start)

    def __repr__(self):
        start = f", start={self.start}" if self.start else ""
        return f"Discrete({self.n}{start})"


class Box(_Space):
    """The box ``low <= x <= high`` of float64 vectors, as Gymnasium's ``spaces.Box`` with
    ``dtype=np.float64`` (classic-control observations are float32 there, same bounds).
    ``sample`` draws as Gymnasium's: uniform on [low, high], exponential from a finite bound,
    normal where both are infinite; the same numbers for the same ``seed``.

    >>> box = Box([-1.0, -math.inf], [1.0, math.inf])
    >>> box.shape, box.contains([0.5, -1e9]), box.contains([2.0, 0.0]), box == Box([-1, 0], [1, 0])
    ((2,), True, False, False)
    """

    def __init__(self, low, high):
        self.low, self.high = np.array(low, dtype=float), np.array(high, dtype=float)
        if self.low.ndim != 1 or self.low.shape != self.high.shape or np.any(self.low > self.high):
            raise ValueError(f"low and high must be vectors of one length with low <= high, "
                             f"got low={low!r}, high={high!r}")
        super().__init__(self.high.shape, np.float64)

    def sample(self):
        """A float64 vector drawn in the box (see the class docstring)."""
        below, above = np.isfinite(self.low), np.isfinite(self.high)
        x = np.empty(self.shape)
        x[~below & ~above] = self.np_random.normal(size=np.sum(~below & ~above))
        x[below & ~above] = self.np_random.exponential(size=np.sum(below & ~above)) + \
            self.low[below & ~above]
        x[~below & above] = self.high[~below & above] - \
            self.np_random.exponential(size=np.sum(~below & above))
        x[below & above] = self.np_random.uniform(self.low[below & above],
                                                  self.high[below & above])
        return x

    def contains(self, x):
        """True if ``x`` (cast to float64 if not an array) has this shape and lies in the box."""
        try:
            x = np.asarray(x, dtype=self.dtype) if not isinstance(x, np.ndarray) else x
        except (TypeError, ValueError):
            return False
        return bool(np.can_cast(x.dtype, self.dtype) and x.shape == self.shape
                    and np.all(self.low <= x) and np.all(x <= self.high))

    def __eq__(self, other):
        return (isinstance(other, Box) and self.shape == other.shape
                and np.array_equal(self.low, other.low) and np.array_equal(self.high, other.high))

    def __repr__(self):
        return f"Box({self.low}, {self.high}, {self.shape}, {self.dtype})"


def _clip(x, low, high):
    """``np.clip(x, low, high)`` for one Python float."""
    return low if x < low else high if x > high else x


def _reset_bounds(options, defaults):
    """``defaults`` (option name -> float) with the entries of ``options`` (None or a dict of
    finite numbers under those names only) put in their place."""
    if options is None:
        return dict(defaults)
    if not isinstance(options, dict):
        raise TypeError(f"options must be None or a dict with keys from {tuple(defaults)}, "
                        f"got {options!r} of type {type(options).__name__}")
    unknown = [key for key in options if key not in defaults]
    if unknown:
        raise ValueError(f"options must have keys from {tuple(defaults)}, got {unknown!r}")
    return {key: _finite(f"options[{key!r}]", options.get(key, default), None, "a finite number")
            for key, default in defaults.items()}


# ---- Shared by both tasks: Gymnasium's Env API around a subclass's physics ----
class _Env:
    """Seeding, step counter, truncation, end-of-episode guard and rendering. A subclass gives
    the physics, ``_transition(state, action) -> (state, reward, terminated)`` and
    ``_observe(state)``, the start box ``_start_box(options) -> (low, high)`` and ``draw``."""

    spec = None                     # gymnasium.make sets the EnvSpec it built this env from
    frame_size = (600, 400)         # render("rgb_array") frame width and height (pixels)

    def __init__(self, max_steps, render_mode):
        self._max_steps = None if max_steps is None else _check_int("max_steps", max_steps, 1)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self._np_random = self._np_random_seed = None   # made on first use, as in Gymnasium
        self._state, self._elapsed, self._ended = None, 0, "before reset()"
        self._figure = self._pose = None                # render's figure, made on first use

    @property
    def max_steps(self):
        """Truncation horizon (steps); None: never (TimeLimit's job)."""
        return self._max_steps

    @property
    def elapsed_steps(self):
        """Steps taken in this episode."""
        return self._elapsed

    @property
    def n_actions(self):
        """``action_space.n`` (Discrete actions only: AttributeError for a Box)."""
        return int(self.action_space.n)

    def _checked_action(self, action):
        """What ``_transition`` takes: the action index, by ``Discrete``'s rule."""
        space = self.action_space
        return _checked_action(action, int(space.n), int(space.start))

    @property
    def obs_dim(self):
        """Observation length."""
        return self.observation_space.shape[0]

    @property
    def unwrapped(self):
        """The env itself, under any wrappers."""
        return self

    @property
    def np_random(self):
        """The env's Generator, seeded by ``reset(seed=...)`` (OS entropy until then)."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = _generator(None)
        return self._np_random

    @np_random.setter
    def np_random(self, value):
        if not isinstance(value, np.random.Generator):
            raise TypeError(f"np_random must be a numpy.random.Generator, got {value!r}")
        self._np_random, self._np_random_seed = value, -1    # -1: seed unknown, as Gymnasium

    def reset(self, *, seed=None, options=None):
        """Start an episode from ``state ~ U(low, high)``; return ``(obs, {})``. An int ``seed``
        re-seeds the env's Generator as Gymnasium's reset does, None continues it; ``options``
        move the start box as in Gymnasium (see the class docstring)."""
        low, high = self._start_box(options)
        if seed is not None:        # np.random.default_rng(seed) is what Gymnasium builds
            self._np_random, self._np_random_seed = _generator(seed)
        draw = self.np_random.uniform(low, high, size=len(self.STATE_NAMES))
        self._start(tuple(draw.tolist()))
        return self._observe(self._state), {}

    def _start(self, state):
        self._state, self._elapsed, self._ended = state, 0, None   # None: episode running
        if self.render_mode == "human":
            self.render()

    def step(self, action):
        """One time step: ``(obs, reward, terminated, truncated, info)``; ``truncated`` on step
        ``max_steps`` (Gymnasium's TimeLimit). After either flag, ``step`` raises RuntimeError
        (Gymnasium only warns) until ``reset`` or a ``state`` assignment; FloatingPointError
        where the parameters would give a non-finite state."""
        checked = self._checked_action(action)
        if self._ended is not None:
            raise RuntimeError(f"step(action={action!r}) called {self._ended}; call "
                               f"reset(seed=...) or assign env.state to start an episode")
        state, reward, terminated = self._transition(self._state, checked)
        if not all(map(math.isfinite, state)):   # never a silent inf or nan observation
            raise FloatingPointError(f"{self!r} stepped from {self._state} to the non-finite "
                                     f"state {state}: these parameters overflow float64")
        self._state, self._elapsed = state, self._elapsed + 1
        truncated = self._max_steps is not None and self._elapsed >= self._max_steps
        if terminated or truncated:
            how = "terminated" if terminated else "truncated"
            self._ended = f"after the episode ended ({how} at step {self._elapsed})"
        if self.render_mode == "human":
            self.render()
        return self._observe(self._state), reward, terminated, truncated, {}

    @property
    def state(self):
        """Tuple of floats named by ``STATE_NAMES``; assigning one starts a new episode."""
        return self._state

    @state.setter
    def state(self, value):
        self._start(_finite_floats(f"{type(self).__name__}.state", value, self.STATE_NAMES))

    def render(self):
        """Draw the current state with ``draw``: for ``render_mode="rgb_array"`` return it as an
        (H, W, 3) uint8 frame, (W, H) = ``frame_size``; for "human" show it in a matplotlib
        window for 1 / ``metadata["render_fps"]`` s and return None. As Gymnasium's, without a
        ``render_mode`` it warns and returns None. Where matplotlib's backend has no window (no
        display: Agg), "human" warns once per figure and draws unshown and unpaced (Gymnasium's
        pygame raises there)."""
        if self.render_mode is None:
            warnings.warn(f"render() does nothing with render_mode=None; construct the env with "
                          f"render_mode in {self.metadata['render_modes']}", stacklevel=2)
            return None
        if self._state is None:
            raise RuntimeError("render() called before reset(); call reset(seed=...) first")
        if self._figure is None:
            size = (self.frame_size[0] / 100, self.frame_size[1] / 100)   # inches at 100 dpi
            if self.render_mode == "human":
                import matplotlib.pyplot as plt
                self._figure = plt.figure(figsize=size, dpi=100)
                if self._figure.canvas.required_interactive_framework is None:
                    warnings.warn(f"render_mode='human' shows no window: matplotlib's backend "
                                  f"{plt.get_backend()!r} has none (no display?); frames are "
                                  f"drawn unshown, use render_mode='rgb_array'", stacklevel=2)
            else:
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                from matplotlib.figure import Figure
                self._figure = FigureCanvasAgg(Figure(figsize=size, dpi=100)).figure
            self._pose = self.draw(self._figure.add_axes((0.0, 0.0, 1.0, 1.0)))
        self._pose(self._observe(self._state))
        if self.render_mode == "human":
            if self._figure.canvas.required_interactive_framework is not None:   # a window
                import matplotlib.pyplot as plt
                plt.pause(1.0 / self.metadata["render_fps"])
            return None
        self._figure.canvas.draw()
        return np.array(self._figure.canvas.buffer_rgba())[:, :, :3]

    def close(self):
        """Close the render window or figure, if any; safe to call again."""
        if self._figure is not None and self.render_mode == "human":
            import matplotlib.pyplot as plt
            plt.close(self._figure)
        self._figure = self._pose = None

    def __getstate__(self):
        """For pickle and copy: all but the render figure, which ``render`` draws anew."""
        return {**self.__dict__, "_figure": None, "_pose": None}

    @staticmethod
    def _frame(ax, xlim, ylim):
        """Axes ``ax`` as a blank scene in metres: equal scales, no ticks or frame."""
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_axis_off()

    def __repr__(self):
        args = ", ".join(f"{name}={getattr(self, name)!r}" for name in self.PARAMETERS)
        return f"{type(self).__name__}({args})"


class Pendulum(_Env):
    r"""Inverted-pendulum swing-up with length and mass, discretised torques ([12], [13]).

    A uniform rod of mass m and length l hangs from a frictionless pivot; a torque u at the
    pivot must swing it up and hold it upright. θ = 0 is upright (the goal), θ = ±π hangs
    down; θ and u are counter-clockwise. ``state = (θ, θ̇)``, θ never wrapped.

    Observation (float64; Gymnasium: float32), ``observation_space`` bounds: cos θ in [-1, 1],
    sin θ in [-1, 1], θ̇ (rad/s) in [-8, 8]. Actions: ``Discrete(len(torques))``, action i
    applies u = clip(torques[i], -2, 2) N m (discretised for the DQN, the paper's); with
    ``continuous=True`` Gymnasium's ``Box(-2, 2, (1,))`` (float64 here), action [u]. Given the
    same float64 torques, "v1" steps as Gymnasium's Pendulum-v1 bit for bit (states, rewards,
    observations rounded to float32). Given a float32 torque, Gymnasium rounds its torque terms
    in float32 (NumPy's promotion) and this step does not: rewards from one state differ by less
    than 1e-9 (tests/test_envs.py checks it), so trajectories drift apart over an episode.
    Dynamics: inertia m l²/3 about the pivot, gravity torque (m g l/2) sin θ, so

    .. math:: \ddot\theta = \frac{3g}{2l}\sin\theta + \frac{3}{m l^2}\,u

    (the mass only scales the torque term); semi-implicit Euler, dt = 0.05 s, |θ̇| <= 8:
    "v1" (Gymnasium Pendulum-v1): θ̇' = clip(θ̇ + θ̈ dt, -8, 8), θ' = θ + θ̇' dt;
    "v0" (gym <= 0.20 Pendulum-v0, the paper's): θ̇* = θ̇ + θ̈ dt, θ' = θ + θ̇* dt,
    θ̇' = clip(θ̇*, -8, 8). They differ only where the clip acts (short, light experts).
    Reward: -(wrap(θ)² + 0.1 θ̇² + 0.001 u²) on the PRE-step state, wrap(θ) = ((θ + π) mod
    2π) - π (floored), in [-(π² + 6.4 + 0.004), 0] = [-16.2736044, 0].
    Start: θ ~ U(-x_init, x_init), θ̇ ~ U(-y_init, y_init); x_init = π, y_init = 1 unless
    ``reset(options=...)`` gives them, as in Gymnasium. End: never terminated; truncated.

    Parameters (read-only; ``gravity_coefficient``, ``torque_coefficient`` follow them)
        length, mass : float, default 1.0 -- rod length l (m), mass m (kg); Table 1 experts.
        gravity : float, default 10.0 -- g (m/s²); Gymnasium's 10.0, not 9.81.
        torques : sequence of float, default ``PAPER_TORQUES`` -- N m per discrete action.
        continuous : bool, default False -- True: the action is the torque (no ``torques``).
        max_steps : int or None, default 200 -- truncation horizon (paper Table 2: 200).
        version : {"v1", "v0"}, default "v1" -- integrator order, see Dynamics.
        render_mode : {None, "rgb_array", "human"} -- what ``render`` does (both envs).

    >>> env = Pendulum(length=0.5, version="v0")
    >>> env.reset(seed=0)[0].shape, env.action_space, env.observation_space.high.tolist()
    ((3,), Discrete(5), [1.0, 1.0, 8.0])
    >>> env.state = (math.pi, 0.0)                  # hanging down, at rest
    >>> round(env.step(4)[1], 7)                    # the reward of u = +2 N m
    -9.8736044
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}   # 1/dt: real time
    frame_size = (500, 500)
    dt = 0.05                   # integration step (s)
    max_speed = 8.0             # speed clip |θ̇| <= 8 (rad/s)
    max_torque = 2.0            # actuator limit |u| <= 2 (N m)
    speed_cost = 0.1            # weight of θ̇² in the cost
    torque_cost = 0.001         # weight of u² in the cost
    STATE_NAMES = ("theta", "theta_dot")
    PARAMETERS = ("length", "mass", "gravity", "torques", "continuous", "max_steps", "version")

    def __init__(self, length=1.0, mass=1.0, gravity=10.0, torques=PAPER_TORQUES,
                 continuous=False, max_steps=200, version="v1", render_mode=None):
        self._length = _finite("length", length, 0.0, "a finite positive number (m)")
        self._mass = _finite("mass", mass, 0.0, "a finite positive number (kg)")
        self._gravity = _finite("gravity", gravity, 0.0, "a finite positive number (m/s^2)")
        if not isinstance(continuous, (bool, np.bool_)):
            raise TypeError(f"continuous must be a bool, got {continuous!r} of type "
                            f"{type(continuous).__name__}")
        if continuous and torques is not PAPER_TORQUES and torques is not None:
            raise ValueError(f"torques must be left out (or None) with continuous=True, where "
                             f"the action is the torque, got torques={torques!r}")
        self._torques = None if continuous else _finite_floats("torques", torques)
        if not isinstance(version, str) or version not in PENDULUM_VERSIONS:
            raise ValueError(f"version must be one of {PENDULUM_VERSIONS}, got {version!r}")
        self._version = version
        _check_derived(self, {"gravity_coefficient": ("gravity", "length"),
                              "torque_coefficient": ("mass", "length")})
        super().__init__(max_steps, render_mode)
        self.action_space = (Box([-self.max_torque], [self.max_torque]) if continuous
                             else Discrete(len(self._torques)))
        self.observation_space = Box([-1.0, -1.0, -self.max_speed], [1.0, 1.0, self.max_speed])

    @property
    def length(self):
        return self._length

    @property
    def mass(self):
        return self._mass

    @property
    def gravity(self):
        return self._gravity

    @property
    def torques(self):
        """The torque of each discrete action (N m); None where ``continuous``."""
        return self._torques

    @property
    def continuous(self):
        return self._torques is None

    @property
    def version(self):
        return self._version

    @property
    def gravity_coefficient(self):
        """3g/(2l) (1/s²): θ̈ per unit sin θ."""
        return 3 * self._gravity / (2 * self._length)

    @property
    def torque_coefficient(self):
        """3/(m l²) (1/(kg m²)): θ̈ per N m, 1 / inertia."""
        return 3.0 / (self._mass * self._length**2)

    def _checked_action(self, action):
        """The torque u (N m) of ``action``: ``torques[action]``, or ``action[0]`` if continuous."""
        if self.continuous:
            return _checked_torque(action, self.max_torque)
        return self._torques[super()._checked_action(action)]

    def _transition(self, state, torque):
        theta, theta_dot = state
        u = _clip(torque, -self.max_torque, self.max_torque)
        wrapped = (theta + math.pi) % (2.0 * math.pi) - math.pi          # in [-π, π)
        # squares as ** (libm pow), as Gymnasium's Pendulum: x * x can differ in the last bit
        cost = wrapped**2 + self.speed_cost * theta_dot**2 + self.torque_cost * u**2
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

    @staticmethod
    def _start_box(options):
        half = _reset_bounds(options, {"x_init": math.pi, "y_init": 1.0})
        for key, value in half.items():
            if value < 0:
                raise ValueError(f"options[{key!r}] must be a half-width >= 0, got {value!r}")
        high = np.array([half["x_init"], half["y_init"]])
        return -high, high

    def draw(self, ax):
        """Draw the rod (a 4-point line in colour "C0" with round ends) and the pivot (a gray
        4-point dot) in matplotlib Axes ``ax``, in metres, 1.2 l around the pivot; return
        ``pose(obs)``, which moves the drawing to observation ``obs`` and returns its artists."""
        reach = 1.2 * self._length
        self._frame(ax, (-reach, reach), (-reach, reach))
        rod, = ax.plot([], [], "-", color="C0", lw=4, solid_capstyle="round")
        ax.plot([0.0], [0.0], "o", color="0.3", ms=4)                   # the pivot

        def pose(obs):
            cos_t, sin_t = obs[0], obs[1]
            rod.set_data([0.0, -self._length * sin_t], [0.0, self._length * cos_t])  # θ ccw
            return (rod,)
        return pose


class CartPole(_Env):
    r"""Cart-pole balancing (Barto, Sutton & Anderson [14]; Gym/Gymnasium CartPole [12, 13]).

    A pole is hinged on a cart moving on a frictionless track; pushing the cart left or
    right must keep the pole upright and the cart on the track. θ = 0 is upright, positive
    θ leans towards +x.

    Observation = ``state`` (float64; Gymnasium: float32), bounds as Gymnasium's: x (m) ±4.8,
    ẋ (m/s) ±inf, θ (rad) ±0.419, θ̇ (rad/s) ±inf (twice the termination limits).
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
    Start: (x, ẋ, θ, θ̇) ~ U(low, high)⁴; low = -0.05, high = 0.05 unless
    ``reset(options=...)`` gives them, as in Gymnasium. End: terminated when |x| > 2.4 or
    |θ| > 12° (strict, new state); truncated at ``max_steps`` (CartPole-v0, the paper's: 200).

    Parameters (read-only)
        length : float, default 0.5 -- HALF the pole length l (m), pivot to centre of mass
            (Gymnasium's ``length``). Paper: agent 0.5, experts 0.1, 0.3, 1.2, 1.5, 2.0.
        masscart, masspole : float, default 1.0, 0.1 -- cart mass m_c (Table 1 varies it),
            pole mass m_p (kg). gravity : float, default 9.8 -- g (m/s²).
        max_steps, render_mode : as for ``Pendulum``.

    Gymnasium's ``CartPoleEnv`` caches ``total_mass`` and ``polemass_length`` in ``__init__``,
    so assigning its ``masscart`` later changes nothing. With ``masscart=0.001`` (a paper
    expert) one push from rest changes θ̇ by 11.5 rad/s; from rest every episode ends at step 2.

    >>> env = CartPole(masscart=0.001)
    >>> env.state = (0.0, 0.0, 0.0, 0.0)
    >>> env.step(1)[1:3], env.elapsed_steps, round(env.state[3], 1)   # reward, terminated
    ((1.0, False), 1, -11.5)
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}   # 1/tau: real time
    tau = 0.02                                          # integration step (s)
    force_mag = 10.0                                    # |F| of a push (N)
    x_threshold = 2.4                                   # terminated when |x| > 2.4 (m)
    theta_threshold_radians = 12 * 2 * math.pi / 360    # terminated when |θ| > 12° (rad)
    STATE_NAMES = ("x", "x_dot", "theta", "theta_dot")
    PARAMETERS = ("length", "masscart", "masspole", "gravity", "max_steps")

    def __init__(self, length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, max_steps=200,
                 render_mode=None):
        self._length = _finite("length", length, 0.0, "a finite positive number (m)")
        self._masscart = _finite("masscart", masscart, 0.0, "a finite positive number (kg)")
        self._masspole = _finite("masspole", masspole, 0.0, "a finite positive number (kg)")
        self._gravity = _finite("gravity", gravity, 0.0, "a finite positive number (m/s^2)")
        _check_derived(self, {"total_mass": ("masscart", "masspole"),
                              "polemass_length": ("masspole", "length")})
        super().__init__(max_steps, render_mode)
        self.action_space = Discrete(2)
        high = [2 * self.x_threshold, math.inf, 2 * self.theta_threshold_radians, math.inf]
        self.observation_space = Box(-np.array(high), high)

    @property
    def length(self):
        return self._length

    @property
    def masscart(self):
        return self._masscart

    @property
    def masspole(self):
        return self._masspole

    @property
    def gravity(self):
        """Gravitational acceleration g (m/s²)."""
        return self._gravity

    @property
    def total_mass(self):
        """M = m_c + m_p."""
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
        # squares as products, as Gymnasium's CartPole (np.square): pow can differ in the last bit
        temp = (force + polemass_length * (theta_dot * theta_dot) * sin_t) / total_mass
        theta_acc = (self._gravity * sin_t - cos_t * temp) / (   # np.square in Gymnasium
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

    @staticmethod
    def _start_box(options):
        box = _reset_bounds(options, {"low": -0.05, "high": 0.05})
        if box["low"] > box["high"]:
            raise ValueError(f"options['low'] must be <= options['high'], got {box}")
        return box["low"], box["high"]

    def draw(self, ax):
        """Draw the track (a gray 0.8-point line at y = 0), the cart (black, 0.4 m x 0.24 m,
        centred on (x, 0)) and the pole (2 l long, a 4-point line in colour "C0" with round
        ends) in matplotlib Axes ``ax``, in metres: x within ±1.2 ``x_threshold``, y from
        -0.3 to 2.2 l. Return ``pose(obs)``, which moves the drawing to observation ``obs``."""
        from matplotlib.patches import Rectangle
        self._frame(ax, (-1.2 * self.x_threshold, 1.2 * self.x_threshold),
                    (-0.3, 2.2 * self._length))
        ax.axhline(0.0, ls="-", color="0.6", lw=0.8, solid_capstyle="butt")
        cart = ax.add_patch(Rectangle((-0.2, -0.12), 0.4, 0.24, color="k"))
        pole, = ax.plot([], [], "-", color="C0", lw=4, solid_capstyle="round")

        def pose(obs):
            x, theta = obs[0], obs[2]
            cart.set_x(x - 0.2)
            pole.set_data([x, x + 2 * self._length * math.sin(theta)],
                          [0.0, 2 * self._length * math.cos(theta)])
            return cart, pole
        return pose


# ---- Construction by name, the paper's experts, and Gymnasium's registry ----
def make(name, **params):
    """``Pendulum`` or ``CartPole`` by name, built with constructor keywords ``params``.

    >>> make("CartPole", **PAPER_EXPERTS["CartPole"]["agent"])
    CartPole(length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, max_steps=200)
    """
    classes = {"Pendulum": Pendulum, "CartPole": CartPole}
    if not isinstance(name, str) or name not in classes:
        raise ValueError(f"name must be one of {tuple(classes)}, got {name!r}")
    _check_keywords(classes[name], params)
    return classes[name](**params)


def _check_keywords(cls, params):
    """Refuse a keyword that ``cls`` does not take, naming the ones it does."""
    accepted = tuple(inspect.signature(cls).parameters)
    for key in params:
        if key not in accepted:
            close = " or ".join(difflib.get_close_matches(key, accepted, n=2))
            raise TypeError(f"{cls.__name__} got an unexpected keyword argument {key!r}"
                            f"{f' (did you mean {close}?)' if close else ''}; it takes {accepted}")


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


GYMNASIUM_IDS = {
    "smmotil/CartPole-v1": (CartPole, {}, 500, 475.0),
    "smmotil/Pendulum-v0": (Pendulum, {"version": "v0"}, 200, None),
    "smmotil/Pendulum-v1": (Pendulum, {"version": "v1"}, 200, None),
}
"""Gymnasium id -> (class, constructor keywords, TimeLimit steps, reward threshold), the
values of Gymnasium's CartPole-v1, Pendulum-v1 and gym's Pendulum-v0."""


def _gymnasium_class(base):
    """``base`` and ``gymnasium.Env``, with Gymnasium's spaces (the same sets, float64 boxes)."""
    import gymnasium

    def space(ours):
        if isinstance(ours, Discrete):
            return gymnasium.spaces.Discrete(ours.n, start=ours.start)
        return gymnasium.spaces.Box(ours.low, ours.high, dtype=np.float64)

    class GymnasiumEnv(base, gymnasium.Env):
        def __init__(self, **params):
            _check_keywords(base, params)
            super().__init__(**params)
            self.action_space, self.observation_space = map(
                space, (self.action_space, self.observation_space))
    GymnasiumEnv.__name__ = GymnasiumEnv.__qualname__ = f"Gymnasium{base.__name__}"
    GymnasiumEnv.__doc__ = base.__doc__
    return GymnasiumEnv


def __getattr__(name):
    """``GymnasiumPendulum`` and ``GymnasiumCartPole``, the registered classes, are made on first
    use (PEP 562's module ``__getattr__``): importing this file does not import Gymnasium, and
    pickle and the registry's string entry points find them by name."""
    bases = {"GymnasiumPendulum": Pendulum, "GymnasiumCartPole": CartPole}
    if name not in bases:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    cls = globals()[name] = _gymnasium_class(bases[name])
    return cls


def register_gymnasium():
    """Register ``GYMNASIUM_IDS`` with Gymnasium, entry points ``"envs:GymnasiumPendulum"`` and
    ``"envs:GymnasiumCartPole"``; TimeLimit truncates (``max_steps=None``). It runs by itself
    once both this file and Gymnasium are imported, in either order; again, it does nothing."""
    import gymnasium
    for env_id, (base, params, steps, threshold) in GYMNASIUM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=f"{__name__}:Gymnasium{base.__name__}",
                               max_episode_steps=steps, reward_threshold=threshold,
                               kwargs={**params, "max_steps": None})


class _RegisterOnGymnasiumImport:
    """A finder on ``sys.meta_path`` that waits for ``import gymnasium``. Then it removes itself,
    finds Gymnasium with the usual finders and stands in as the loader of its spec, so that
    ``register_gymnasium()`` runs right after Gymnasium's own module has run. (Without it,
    ``import envs`` then ``gymnasium.make("envs:...")`` would fail: the ``envs:`` prefix only
    imports this file, which does nothing when it is imported already.)"""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None                         # every other import: the usual finders
        sys.meta_path.remove(self)              # once; and find_spec below must skip it
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            self.loader, spec.loader = spec.loader, self
        return spec

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        module.__spec__.loader = module.__loader__ = self.loader   # Gymnasium's, as usual
        self.loader.exec_module(module)         # runs gymnasium/__init__.py
        register_gymnasium()


if "gymnasium" in sys.modules:    # imported already (gymnasium.make("envs:...") has)
    register_gymnasium()
else:                             # or when it is, later
    sys.meta_path.insert(0, _RegisterOnGymnasiumImport())
