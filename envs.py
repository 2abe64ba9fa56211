"""Pendulum and CartPole with pole length and mass as honest parameters, matching Gymnasium.

The paper [1] trains experts and agents on Pendulum and CartPole whose length and mass vary.
Both are written out in plain Python (``math`` on floats, one NumPy array per step) so every
equation is visible; Gymnasium [13] (successor of OpenAI Gym [12]) is only a test oracle.

Paper map
    Table 1, agent and experts   -> ``PAPER_EXPERTS``, ``expert_params``
    Sec. 4, "Pendulum-v0"        -> ``Pendulum(version="v0")`` (default "v1": Gymnasium's)
    Sec. 4, "CartPole-v0"        -> ``CartPole`` (physics of [14]; v0 = 200-step limit)
    App. Table 2, max steps 200  -> ``max_steps=200`` (both constructors)

Notation: θ angle from upright (rad), θ̇ its rate (rad/s), u torque (N m), F force (N), x cart
position (m), l length (m; CartPole: HALF the pole), m, m_c, m_p masses (kg), g (m/s²).

Use: ``env = make("CartPole"); obs, info = env.reset(seed=0)``, then ``env.step(action)``. Where
Gymnasium is installed, importing this file imports it and registers three ids (the file's last
lines): ``gymnasium.make("envs:smmotil/CartPole-v1", length=1.2)``; numpy alone runs the rest.
Test: ``python -m pytest tests/test_envs.py envs.py``. References (numbered as in the README): [1]
Sebag, Cohen, Deisenroth, arXiv:2307.10810. [12] Brockman et al., OpenAI Gym, arXiv:1606.01540.
[13] Towers et al., Gymnasium, arXiv:2407.17032. [14] Barto, Sutton, Anderson, IEEE Trans. SMC
13(5):834-846, 1983.
"""

import inspect
import math
import numbers
import operator
import sys
import warnings

import numpy as np

PAPER_EXPERTS = {
    "Pendulum": {"agent": {"length": 1.0, "mass": 1.0},
                 "experts": {"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                             "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}},
    "CartPole": {"agent": {"length": 0.5, "masscart": 1.0},
                 "experts": {"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                             "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}},
}
"""Paper Table 1: the agent, five experts per varied parameter (CartPole ``length``: HALF pole)."""

PAPER_TORQUES = (-2.0, -1.0, 0.0, 1.0, 2.0)   # Pendulum's N m per action: the paper's, for the DQN
PENDULUM_VERSIONS = ("v0", "v1")   # integrators of gym <= 0.20 [12] (the paper's), of Gymnasium


# ---- Gymnasium's Env API, shared by both envs (a reader of the physics may skip it) ----
class _Env:
    """Seeding, step counter, truncation, end-of-episode guard and rendering around a subclass's
    ``_transition(state, action) -> (state, reward, terminated)``, ``_observe(state)``, start box
    ``_start_box(options) -> (low, high)``, ``draw``. Observations: float64 (Gymnasium: float32)."""

    spec = None                     # gymnasium.make sets the EnvSpec it built this env from
    frame_size = (600, 400)         # render("rgb_array") frame width and height (pixels)

    def __init__(self, max_steps, render_mode):
        self._max_steps = None if max_steps is None else _check_int("max_steps", max_steps, 1)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self._state, self._elapsed, self._ended = None, 0, "before reset()"
        self._np_random = self._np_random_seed = self._figure = self._pose = None   # on first use

    max_steps = property(lambda self: self._max_steps, doc="Truncation horizon; None: never.")
    elapsed_steps = property(lambda self: self._elapsed, doc="Steps taken in this episode.")
    n_actions = property(lambda self: int(self.action_space.n), doc="``action_space.n``.")
    obs_dim = property(lambda self: self.observation_space.shape[0], doc="Observation length.")
    unwrapped = property(lambda self: self, doc="The env itself, under any wrappers.")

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
        """Start an episode, ``state ~ U(low, high)``, and return ``(obs, {})``. As Gymnasium's:
        an int ``seed`` re-seeds the Generator, None continues it; ``options`` move the box."""
        low, high = self._start_box(options)
        if seed is not None:        # np.random.default_rng(seed) is what Gymnasium builds
            self._np_random, self._np_random_seed = _generator(seed)
        draw = self.np_random.uniform(low, high, size=len(self.STATE_NAMES))
        self._start(tuple(draw.tolist()))
        return self._observe(self._state), {}

    def _start(self, state):
        self._state, self._elapsed, self._ended = state, 0, None   # None: the episode runs
        if self.render_mode == "human":
            self.render()

    def _checked_action(self, action):
        """What ``_transition`` takes: the action index, by ``Discrete``'s rule."""
        return _checked_action(action, int(self.action_space.n), int(self.action_space.start))

    def step(self, action):
        """One step: ``(obs, reward, terminated, truncated, info)``, truncated on step ``max_steps``
        (Gymnasium's TimeLimit). After either flag it raises RuntimeError (Gymnasium warns) until
        ``reset`` or a ``state`` assignment; FloatingPointError for a non-finite new state."""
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
        """Draw the state with ``draw``. "rgb_array": return an (H, W, 3) uint8 frame, (W, H) =
        ``frame_size``; "human": show it in a matplotlib window for 1 / ``render_fps`` s, return
        None (a backend with no window, Agg without a display, warns once and draws unshown and
        unpaced; Gymnasium's pygame raises); no ``render_mode``: warn, return None (Gymnasium's)."""
        if self.render_mode is None:
            warnings.warn(f"render() does nothing with render_mode=None; construct the env with "
                          f"render_mode in {self.metadata['render_modes']}", stacklevel=2)
            return None
        if self._state is None:
            raise RuntimeError("render() called before reset(); call reset(seed=...) first")
        if self._figure is None:
            self._figure = _new_figure(self.render_mode, self.frame_size)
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

    def __repr__(self):
        args = ", ".join(f"{name}={getattr(self, name)!r}" for name in self.PARAMETERS)
        return f"{type(self).__name__}({args})"


class Pendulum(_Env):
    r"""Inverted-pendulum swing-up with length and mass, discretised torques ([12], [13]).

    A uniform rod of mass m and length l hangs from a frictionless pivot; a torque u at the
    pivot must swing it up and hold it upright. θ = 0 is upright (the goal), θ = ±π hangs
    down; θ and u are counter-clockwise. ``state = (θ, θ̇)``, θ never wrapped. Observation,
    ``observation_space`` bounds: cos θ, sin θ in [-1, 1], θ̇ (rad/s) in [-8, 8]. Actions:
    ``Discrete(len(torques))``, action i applies u = clip(torques[i], -2, 2) N m (the paper's
    discretisation for the DQN); ``continuous=True``: Gymnasium's ``Box(-2, 2, (1,))`` (float64
    here), action [u], clipped to [-2, 2] as Gymnasium does (NaN, ±inf refused). "v1" steps as
    Gymnasium's Pendulum-v1 bit for bit (states, rewards), a float32 u included: its terms
    0.001 u² and 3u/(m l²) are rounded in float32, as NumPy does inside Gymnasium.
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
        gravity : float, default 10.0 -- g (m/s²); Gymnasium's 10.0 (its keyword ``g``).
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

    length = property(lambda self: self._length)
    mass = property(lambda self: self._mass)
    gravity = property(lambda self: self._gravity)
    torques = property(lambda self: self._torques, doc="N m per action; None if ``continuous``.")
    continuous = property(lambda self: self._torques is None)
    version = property(lambda self: self._version)
    # θ̈ per unit sin θ, 3g/(2l) (1/s²), and per N m, 3/(m l²) = 1 / inertia (1/(kg m²))
    gravity_coefficient = property(lambda self: 3 * self._gravity / (2 * self._length))
    torque_coefficient = property(lambda self: 3.0 / (self._mass * self._length**2))

    def _checked_action(self, action):
        """The torque u (N m) of ``action``: ``torques[action]``, or ``action[0]`` if continuous."""
        if self.continuous:
            return _checked_torque(action, self.max_torque)
        return self._torques[super()._checked_action(action)]

    def _transition(self, state, torque):
        theta, theta_dot = state
        u = _clip(torque, -self.max_torque, self.max_torque)
        wrapped = (theta + math.pi) % (2.0 * math.pi) - math.pi          # in [-π, π)
        # squares as ** (libm pow), as Gymnasium's Pendulum: x * x can differ in the last bit;
        # float(...): a float32 u makes its two terms float32, as in Gymnasium (else a no-op)
        cost = wrapped**2 + self.speed_cost * theta_dot**2 + float(self.torque_cost * u**2)
        theta_acc = self.gravity_coefficient * math.sin(theta) + float(self.torque_coefficient * u)
        free_theta_dot = theta_dot + theta_acc * self.dt                  # before the clip
        new_theta_dot = _clip(free_theta_dot, -self.max_speed, self.max_speed)
        # v1 moves the angle with the clipped speed, v0 (old gym) with the unclipped one
        new_theta = theta + (free_theta_dot if self._version == "v0" else new_theta_dot) * self.dt
        return (new_theta, new_theta_dot), -cost, False

    @staticmethod
    def _observe(state):   # (θ, θ̇) -> (cos θ, sin θ, θ̇)
        return np.array((math.cos(state[0]), math.sin(state[0]), state[1]))

    @staticmethod
    def _start_box(options):
        half = _reset_bounds(options, {"x_init": math.pi, "y_init": 1.0})
        for key, value in half.items():     # uniform needs a finite width 2 * value
            if not 0 <= value <= sys.float_info.max / 2:
                raise ValueError(f"options[{key!r}] must be a half-width >= 0 and <= "
                                 f"{sys.float_info.max / 2} (rad or rad/s), got {value!r}")
        high = np.array([half["x_init"], half["y_init"]])
        return -high, high

    def draw(self, ax):
        """Draw the rod (a 4-point line in colour "C0" with round ends) and the pivot (a gray
        4-point dot) in matplotlib Axes ``ax``, in metres, 1.2 l around the pivot; return
        ``pose(obs)``, which moves the drawing to observation ``obs`` and returns its artists."""
        reach = 1.2 * self._length
        ax.set(xlim=(-reach, reach), ylim=(-reach, reach), aspect="equal")   # metres, blank
        ax.set_axis_off()
        rod, = ax.plot([], [], "-", color="C0", lw=4, solid_capstyle="round")
        ax.plot([0.0], [0.0], "o", color="0.3", ms=4)                   # the pivot

        def pose(obs):
            cos_t, sin_t = obs[0], obs[1]
            rod.set_data([0.0, -self._length * sin_t], [0.0, self._length * cos_t])  # θ ccw
            return (rod,)
        return pose


class CartPole(_Env):
    r"""Cart-pole balancing (Barto, Sutton & Anderson [14]; Gym/Gymnasium CartPole [12, 13]).

    A pole is hinged on a cart moving on a frictionless track; pushing the cart left or right
    must keep the pole upright and the cart on the track. θ = 0 is upright, positive θ leans
    towards +x. Observation = ``state``, bounds as Gymnasium's: x (m) ±4.8, ẋ (m/s) ±inf, θ
    (rad) ±0.419, θ̇ (rad/s) ±inf (twice the termination limits). Actions: ``Discrete(2)``, 0
    pushes the cart with F = -10 N, 1 with F = +10 N. Dynamics, with l the HALF pole length,
    M = m_c + m_p (``total_mass``) and m_p l (``polemass_length``), both computed from the
    parameters on every step (Gymnasium's ``CartPoleEnv`` caches them in ``__init__``, so
    assigning its ``masscart`` later changes nothing):

    .. math::

        t = \frac{F + m_p l \dot\theta^2 \sin\theta}{M}, \quad
        \ddot\theta = \frac{g\sin\theta - t\cos\theta}{l\,(4/3 - m_p\cos^2\theta / M)},
        \quad \ddot x = t - \frac{m_p l\,\ddot\theta\cos\theta}{M};

    explicit Euler, tau = 0.02 s, positions with the OLD velocities: x += tau ẋ, ẋ += tau ẍ,
    θ += tau θ̇, θ̇ += tau θ̈. Reward: 1.0 on every step, the terminating one included.
    Start: (x, ẋ, θ, θ̇) ~ U(low, high)⁴; low = -0.05, high = 0.05 unless
    ``reset(options=...)`` gives them, as in Gymnasium. End: terminated when |x| > 2.4 or
    |θ| > 12° (strict, new state); truncated at ``max_steps`` (CartPole-v0, the paper's: 200).

    Parameters (read-only)
        length : float, default 0.5 -- HALF the pole length l (m), pivot to centre of mass
            (Gymnasium's ``length``). Paper: agent 0.5, experts 0.1, 0.3, 1.2, 1.5, 2.0.
        masscart, masspole : float, default 1.0, 0.1 -- cart mass m_c (Table 1 varies it),
            pole mass m_p (kg). gravity : float, default 9.8 -- g (m/s²). Others: as Pendulum's.

    With ``masscart=0.001`` (a paper expert) one push from rest changes θ̇ by 11.5 rad/s; from
    rest every episode ends at step 2.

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

    length = property(lambda self: self._length)
    masscart = property(lambda self: self._masscart)
    masspole = property(lambda self: self._masspole)
    gravity = property(lambda self: self._gravity, doc="Gravitational acceleration g (m/s²).")
    total_mass = property(lambda self: self._masspole + self._masscart, doc="M = m_c + m_p.")
    polemass_length = property(lambda self: self._masspole * self._length, doc="m_p l (kg m).")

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
        if not box["low"] <= box["high"] or not math.isfinite(box["high"] - box["low"]):
            raise ValueError(f"options['low'] must be <= options['high'], with a finite width "
                             f"high - low for the uniform draw, got {box}")
        return box["low"], box["high"]

    def draw(self, ax):
        """Draw the track (a gray 0.8-point line at y = 0), the cart (black, 0.4 m x 0.24 m,
        centred on (x, 0)) and the pole (2 l long, a 4-point line in colour "C0" with round
        ends) in matplotlib Axes ``ax``, in metres: x within ±1.2 ``x_threshold``, y from
        -0.3 to 2.2 l. Return ``pose(obs)``, which moves the drawing to observation ``obs``."""
        from matplotlib.patches import Rectangle
        ax.set(xlim=(-1.2 * self.x_threshold, 1.2 * self.x_threshold),
               ylim=(-0.3, 2.2 * self._length), aspect="equal")          # metres, blank
        ax.set_axis_off()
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


# ---- Construction by name and the paper's experts ----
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


# ---- Input checks: an error names the argument, what was expected and what was given ----
def _check_keywords(cls, params):
    """Refuse a keyword that ``cls`` does not take, naming the ones it does."""
    accepted = tuple(inspect.signature(cls).parameters)
    for key in params:
        if key not in accepted:
            raise TypeError(f"{cls.__name__} got an unexpected keyword argument {key!r}; it "
                            f"takes {accepted}")


def _finite(name, value, minimum, what):
    """``float(value)`` of a finite real number (int, float or NumPy; not bool) > ``minimum``."""
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be {what}, got {value!r} of type {type(value).__name__}")
    if not math.isfinite(value) or (minimum is not None and value <= minimum):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return float(value)


def _check_int(name, value, minimum):
    """``int(value)`` of an integer >= ``minimum`` (bools refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= {minimum}, "
                        f"got {value!r} of type {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _finite_floats(name, value, labels=None):
    """``value`` as a tuple of finite floats, one per name in ``labels`` (else non-empty)."""
    what = f"{name} must be a {'non-empty' if labels is None else f'length-{len(labels)}'} sequence"
    items = value.tolist() if isinstance(value, np.ndarray) else value
    if isinstance(items, (str, bytes)) or not hasattr(items, "__len__"):
        raise TypeError(f"{what}, got {value!r} of type {type(value).__name__}")
    labels = labels or [f"{name}[{i}]" for i in range(len(items))]
    if len(items) != len(labels) or not items:
        raise ValueError(f"{what}, got {len(items)} values: {value!r}")
    return tuple(_finite(label, x, None, "a finite number") for label, x in zip(labels, items))


def _checked_action(action, n, start):
    """``action`` as an int in ``range(start, start + n)``, by Gymnasium's ``Discrete.contains``
    rule: a Python int (``True`` is 1, as in Python), a NumPy integer scalar or 0-d array."""
    if not isinstance(action, int) and not (isinstance(action, (np.generic, np.ndarray))
                                            and action.shape == () and action.dtype.kind in "iu"):
        raise TypeError(f"action must be an integer in {range(start, start + n)}, got "
                        f"{action!r} of type {type(action).__name__}")
    if not start <= action < start + n:
        raise ValueError(f"action must be an integer in {range(start, start + n)}, got {action!r}")
    return operator.index(action)


def _checked_torque(action, bound):
    """A continuous action's torque ``np.clip``-ed to ±``bound`` as in Gymnasium (float32 kept)."""
    x = np.asarray(action)
    what = f"action must be a shape-(1,) array of one finite torque (N m; clipped to ±{bound})"
    if x.dtype.kind not in "iuf" or not np.can_cast(x.dtype, np.float64):
        raise TypeError(f"{what}, got {action!r} of type {type(action).__name__}")
    if x.shape != (1,) or not np.isfinite(x[0]):
        raise ValueError(f"{what}, got {action!r}")
    u = np.clip(x, -bound, bound)[0]
    return float(u) if u.dtype == np.float64 else u


def _check_derived(env, derived):
    """Refuse parameters whose derived quantities (a property -> its arguments) are 0 or inf."""
    for quantity, args in derived.items():
        try:
            value = getattr(env, quantity)
        except (ZeroDivisionError, OverflowError):   # a product of them left float64's range
            value = math.nan
        if not math.isfinite(value) or value == 0.0:
            given = ", ".join(f"{arg}={getattr(env, arg)!r}" for arg in args)
            raise ValueError(f"{given} give {quantity} = {value!r}; expected parameters whose "
                             f"{quantity} is a finite non-zero float64")


def _reset_bounds(options, defaults):
    """``defaults`` (name -> float) updated from ``options``, None or a dict of finite numbers."""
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


def _clip(x, low, high):   # np.clip for one Python float, 5 times faster than min(max(...))
    return low if x < low else high if x > high else x


def _generator(seed):
    """``(np.random.default_rng(seed), seed)``, for None an OS-entropy seed (Gymnasium's way)."""
    sequence = np.random.SeedSequence(None if seed is None else _check_int("seed", seed, 0))
    return np.random.Generator(np.random.PCG64(sequence)), sequence.entropy


# ---- Spaces: what the envs' users and dqn_numpy read (the Gymnasium classes use Gymnasium's) ----
class Discrete:
    """The actions {start, ..., start + n - 1}, as Gymnasium's ``spaces.Discrete(n, start=0)``;
    ``sample`` gives Gymnasium's samples for the same ``seed``, as Python ints.

    >>> space = Discrete(5)
    >>> space.seed(0), [space.sample() for _ in range(6)], space
    (0, [4, 3, 2, 1, 1, 0], Discrete(5))
    """

    def __init__(self, n, start=0):
        self.n, self.start = _check_int("n", n, 1), _check_int("start", start, -sys.maxsize)
        self.shape, self.dtype, self.np_random = (), np.dtype(np.int64), _generator(None)[0]

    def seed(self, seed=None):
        """Re-seed ``sample`` (``reset`` does not); return the seed, None: one from OS entropy."""
        self.np_random, used = _generator(seed)
        return used

    def sample(self):
        """A uniformly drawn element, as a Python int."""
        return self.start + int(self.np_random.integers(self.n))

    def __repr__(self):
        return f"Discrete({self.n}{f', start={self.start}' if self.start else ''})"


class Box:
    """The float64 box ``low <= x <= high``, as Gymnasium's ``spaces.Box(low, high, dtype=float)``.

    >>> Box([-1.0, -math.inf], [1.0, math.inf])
    Box([ -1. -inf], [ 1. inf], (2,), float64)
    """

    def __init__(self, low, high):
        self.low, self.high = np.array(low, dtype=float), np.array(high, dtype=float)
        if self.low.ndim != 1 or self.low.shape != self.high.shape or not np.all(
                self.low <= self.high):   # False for a NaN bound
            raise ValueError(f"low and high must be vectors of one length with low <= high "
                             f"(no NaN), got low={low!r}, high={high!r}")
        self.shape, self.dtype = self.high.shape, np.dtype(np.float64)

    def __repr__(self):
        return f"Box({self.low}, {self.high}, {self.shape}, {self.dtype})"


# ---- Rendering helpers (matplotlib, imported only when something is drawn) ----
def _new_figure(render_mode, frame_size):
    """A ``frame_size``-pixel figure: a pyplot window for "human", else on an Agg canvas."""
    size = (frame_size[0] / 100, frame_size[1] / 100)   # inches at 100 dpi
    if render_mode != "human":
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        return FigureCanvasAgg(Figure(figsize=size, dpi=100)).figure
    import matplotlib.pyplot as plt
    figure = plt.figure(figsize=size, dpi=100)
    if figure.canvas.required_interactive_framework is None:
        warnings.warn(f"render_mode='human' shows no window: the matplotlib backend "
                      f"{plt.get_backend()!r} has none (no display?)", stacklevel=3)
    return figure


# ---- Gymnasium: the same envs as gymnasium.Env classes, registered (Gymnasium installed) ----
try:
    import gymnasium
except ImportError:     # numpy alone: no Gymnasium classes, the rest of the file works
    gymnasium = None
if gymnasium is not None:
    def _gymnasium_spaces(env):   # the same sets, float64 boxes
        return [gymnasium.spaces.Discrete(s.n, start=s.start) if isinstance(s, Discrete)
                else gymnasium.spaces.Box(s.low, s.high, dtype=np.float64)
                for s in (env.action_space, env.observation_space)]

    class GymnasiumPendulum(Pendulum, gymnasium.Env):
        """``Pendulum`` as a ``gymnasium.Env``, with Gymnasium's spaces."""
        def __init__(self, **params):
            _check_keywords(Pendulum, params)
            super().__init__(**params)
            self.action_space, self.observation_space = _gymnasium_spaces(self)

    class GymnasiumCartPole(CartPole, gymnasium.Env):
        """``CartPole`` as a ``gymnasium.Env``, with Gymnasium's spaces."""
        def __init__(self, **params):
            _check_keywords(CartPole, params)
            super().__init__(**params)
            self.action_space, self.observation_space = _gymnasium_spaces(self)

    # the limits of Gymnasium's CartPole-v1, Pendulum-v1 and gym's Pendulum-v0 (by TimeLimit)
    gymnasium.register("smmotil/CartPole-v1", entry_point=f"{__name__}:GymnasiumCartPole",
                       max_episode_steps=500, reward_threshold=475.0, kwargs={"max_steps": None})
    gymnasium.register("smmotil/Pendulum-v0", entry_point=f"{__name__}:GymnasiumPendulum",
                       max_episode_steps=200, kwargs={"version": "v0", "max_steps": None})
    gymnasium.register("smmotil/Pendulum-v1", entry_point=f"{__name__}:GymnasiumPendulum",
                       max_episode_steps=200, kwargs={"version": "v1", "max_steps": None})
