"""Pendulum and CartPole with pole length and mass as honest parameters, matching Gymnasium.

The paper [1] trains experts and agents on Pendulum and CartPole whose length and mass vary.
Both environments are written out here in plain Python (``math`` on floats, one NumPy
array per step for the observation) so every equation is visible; Gymnasium [13] (the
successor of OpenAI Gym [12]) is only a test oracle and is never imported here.

Paper map
    Sec. 4, "Pendulum-v0"         -> ``Pendulum(version="v0")`` (default "v1": Gymnasium's)
    Sec. 4, "CartPole-v0"         -> ``CartPole`` (physics of [14]; v0 = 200-step limit)
    Table 1, agent and experts    -> ``PAPER_EXPERTS``, ``expert_params``
    App. Table 2, max steps 200   -> ``max_steps=200`` (both constructors)

Notation: θ angle from upright (rad), θ̇ its rate (rad/s), u torque (N m), F force (N), x cart
position (m), l length (m; CartPole: HALF the pole), m, m_c, m_p masses (kg), g (m/s²).

API as Gymnasium's: ``reset(seed=None) -> (obs, info)``, ``step(action) -> (obs, reward,
terminated, truncated, info)``, obs float64.
Test: ``python -m pytest -q --doctest-modules test_smmotil.py envs.py``.

References (numbered as in the README)
    [1] I. Sebag, S. Cohen, M. P. Deisenroth, "On Combining Expert Demonstrations in
        Imitation Learning via Optimal Transport" (shared/paper/combining_experts_ot.tex).
    [12] G. Brockman et al., "OpenAI Gym", arXiv:1606.01540, 2016.
    [13] M. Towers et al., "Gymnasium: A Standard Interface for Reinforcement Learning
        Environments", arXiv:2407.17032, 2024.
    [14] A. G. Barto, R. S. Sutton, C. W. Anderson, "Neuronlike adaptive elements that can
        solve difficult learning control problems", IEEE Trans. SMC 13(5):834-846, 1983.
"""

import math
import numbers
from types import MappingProxyType

import numpy as np

__all__ = ["Pendulum", "CartPole", "make", "PAPER_EXPERTS", "expert_params"]

# ----------------------------------------------------------------------------------------
# Constants of the two tasks (values of Gymnasium 1.4 [13] and gym <= 0.20 [12]).
# ----------------------------------------------------------------------------------------

PENDULUM_DT = 0.05
"""Pendulum integration step (s)."""
PENDULUM_MAX_SPEED = 8.0
"""Pendulum angular-speed clip |θ̇| <= 8 (rad/s)."""
PENDULUM_MAX_TORQUE = 2.0
"""Pendulum actuator limit |u| <= 2 (N m); larger requested torques are saturated."""
PENDULUM_SPEED_COST = 0.1
"""Weight of θ̇² in the Pendulum cost."""
PENDULUM_TORQUE_COST = 0.001
"""Weight of u² in the Pendulum cost."""
PENDULUM_RESET_HIGH = np.array([math.pi, 1.0])
"""Pendulum reset box: (θ, θ̇) ~ U(-high, high), one draw of shape (2,) as in Gymnasium."""

CARTPOLE_TAU = 0.02
"""CartPole integration step (s)."""
CARTPOLE_FORCE_MAG = 10.0
"""Magnitude of the push on the cart (N); action 0 pushes towards -x, action 1 towards +x."""
CARTPOLE_X_THRESHOLD = 2.4
"""CartPole terminates when |x| > 2.4 (m), strictly."""
CARTPOLE_THETA_THRESHOLD = 12 * 2 * math.pi / 360
"""CartPole terminates when |θ| > 12° = 0.20943951023931953 rad, strictly."""
CARTPOLE_RESET_HIGH = 0.05
"""CartPole reset: each of (x, ẋ, θ, θ̇) ~ U(-0.05, 0.05), one draw of shape (4,)."""
CARTPOLE_REWARD = 1.0
"""CartPole reward on every step, the terminating one included."""

PENDULUM_VERSIONS = ("v0", "v1")
"""Supported Pendulum integrator orders (see ``Pendulum``)."""

# Table 1 of the paper [1]. Each experiment varies ONE key of the agent dict; an expert's
# constructor kwargs are the agent dict with that key replaced (see ``expert_params``).
PAPER_EXPERTS = MappingProxyType({
    "Pendulum": MappingProxyType({
        "agent": MappingProxyType({"length": 1.0, "mass": 1.0}),
        "experts": MappingProxyType({"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                                     "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}),
    }),
    "CartPole": MappingProxyType({
        "agent": MappingProxyType({"length": 0.5, "masscart": 1.0}),
        "experts": MappingProxyType({"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                                     "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}),
    }),
})
"""Paper Table 1: agent parameters and the five expert values of each varied parameter.

CartPole ``length`` is the HALF pole length (Gymnasium's convention); Pendulum ``mass`` is
the rod's mass, CartPole ``masscart`` the cart's (the paper's footnote to Sec. 4).
"""


# ----------------------------------------------------------------------------------------
# Validation helpers (bad input -> error naming argument, expectation and value).
# ----------------------------------------------------------------------------------------

def _is_real(value):
    """True for int/float and NumPy real scalars, False for bools and everything else."""
    return (isinstance(value, numbers.Real)
            and not isinstance(value, (bool, np.bool_)))


def _positive_finite(name, value, unit):
    """Return ``float(value)`` after checking it is a finite number > 0, else raise."""
    if not _is_real(value):
        raise TypeError(f"{name} must be a finite positive number ({unit}), "
                        f"got {value!r} of type {type(value).__name__}")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite positive number ({unit}), got {value!r}")
    return value


def _positive_int(name, value):
    """Return ``int(value)`` after checking it is an integer >= 1 (bools rejected)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= 1, "
                        f"got {value!r} of type {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _checked_action(action, n_actions):
    """Slow path of ``step``: return ``action`` as an int in ``range(n_actions)`` or raise.

    NumPy integers (e.g. from ``argmax``) are accepted; bools and floats such as ``1.0``
    are rejected rather than silently truncated.
    """
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, numbers.Integral):
        raise TypeError(f"action must be an integer in range({n_actions}), "
                        f"got {action!r} of type {type(action).__name__}")
    if not 0 <= action < n_actions:
        raise ValueError(f"action must be an integer in range({n_actions}), got {action!r}")
    return int(action)


def _checked_state(value, names, owner):
    """Return ``value`` as a tuple of finite floats of length ``len(names)`` or raise."""
    what = f"{owner}.state must be a length-{len(names)} sequence of finite numbers {names}"
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{what}, got {value!r}")
    try:
        items = tuple(np.asarray(value).tolist()) if isinstance(value, np.ndarray) \
            else tuple(value)
    except TypeError:
        raise TypeError(f"{what}, got {value!r} of type {type(value).__name__}") from None
    if len(items) != len(names):
        raise ValueError(f"{what}, got {len(items)} values: {value!r}")
    out = []
    for name, item in zip(names, items):
        if not _is_real(item):
            raise TypeError(f"{what}, got {name}={item!r} of type {type(item).__name__}")
        item = float(item)
        if not math.isfinite(item):
            raise ValueError(f"{what}, got {name}={item!r}")
        out.append(item)
    return tuple(out)


def _make_rng(seed):
    """Return a fresh ``np.random.Generator`` for ``reset(seed=...)``.

    ``np.random.default_rng(seed)`` is ``Generator(PCG64(SeedSequence(seed)))``, exactly
    what Gymnasium's ``Env.reset(seed=seed)`` builds, so reset states coincide.
    """
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be None, an integer >= 0 or an np.random.SeedSequence, "
                        f"got {seed!r} of type {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be None, an integer >= 0 or an np.random.SeedSequence, "
                         f"got {seed!r}")
    return np.random.default_rng(int(seed))


def _read_only(cls_name, name):
    """Property setter that refuses assignment, pointing at the constructor instead."""
    def setter(self, value):
        raise AttributeError(
            f"{cls_name}.{name} is read-only (tried to assign {value!r}); construct a new "
            f"environment, e.g. make({cls_name!r}, {name}={value!r}), so that every "
            f"quantity derived from the parameters stays consistent")
    return setter


class _EpisodeMixin:
    """Shared episode bookkeeping: seeding, step counter, end-of-episode guard."""

    def _init_episode(self):
        self._rng = None          # created on the first reset, as in Gymnasium
        self._state = None        # tuple of floats once reset() or `state = ...` ran
        self._elapsed = 0
        self._done = True         # True until reset(): step() must not run before it
        self._ended_how = None    # "terminated"/"truncated" after an end, for the message

    def _seed_rng(self, seed):
        if seed is not None:
            self._rng = _make_rng(seed)
        elif self._rng is None:
            # Unseeded first reset: fresh OS entropy, as Gymnasium does. Pass a seed for
            # reproducibility; later unseeded resets continue the same Generator.
            self._rng = np.random.default_rng()

    def _start_episode(self, state):
        self._state = state
        self._elapsed = 0
        self._done = False
        self._ended_how = None

    def _refuse_step(self, action):
        if self._state is None:
            raise RuntimeError(f"step(action={action!r}) called before reset(); call "
                               f"reset(seed=...) or assign env.state first")
        raise RuntimeError(
            f"step(action={action!r}) called after the episode ended ({self._ended_how} "
            f"at step {self._elapsed}); call reset() or assign env.state to start a new one")

    def reset(self, seed=None):
        """Draw a start state uniformly in ``[-RESET_HIGH, RESET_HIGH]``; return ``(obs, {})``.

        One draw of ``Generator.uniform`` with per-component bounds, as Gymnasium's reset
        makes it, so the same seed gives Gymnasium's start state.

        Parameters
        ----------
        seed : int >= 0, np.random.SeedSequence or None
            Re-seeds the env's Generator (``np.random.default_rng(seed)``); None continues
            the current Generator (fresh OS entropy on the very first reset).
        """
        self._seed_rng(seed)
        state = tuple(self._rng.uniform(low=-self.RESET_HIGH, high=self.RESET_HIGH).tolist())
        self._start_episode(state)
        return self._observe(state), {}

    @property
    def state(self):
        """Physical state as a tuple of floats named by ``STATE_NAMES`` (None before the
        first reset): Pendulum ``(θ, θ̇)``, CartPole ``(x, ẋ, θ, θ̇)``.

        Assigning a sequence of that many finite numbers starts a new episode from that
        state (step counter back to 0), so a test can start two implementations alike.
        """
        return self._state

    @state.setter
    def state(self, value):
        self._start_episode(_checked_state(value, self.STATE_NAMES, type(self).__name__))

    @property
    def elapsed_steps(self):
        """Number of ``step`` calls since the last ``reset`` / ``state`` assignment."""
        return self._elapsed

    @property
    def np_random(self):
        """The env's own ``np.random.Generator`` (None before the first ``reset``)."""
        return self._rng


# ----------------------------------------------------------------------------------------
# Pendulum
# ----------------------------------------------------------------------------------------

class Pendulum(_EpisodeMixin):
    r"""Inverted-pendulum swing-up with length and mass, discretised torques (Gym [12], [13]).

    A uniform rod of mass ``m`` and length ``l`` hangs from a frictionless pivot; a torque
    ``u`` at the pivot must swing it up and hold it upright. ``θ = 0`` is upright (the goal),
    ``θ = ±π`` hangs down, positive θ and u are counter-clockwise.

    Observation, float64 array of shape (3,) (Gymnasium returns float32; same values)

    ====  =============  =======  ====  ===
    Num   Observation    Unit     Min   Max
    ====  =============  =======  ====  ===
    0     cos θ          --       -1    1
    1     sin θ          --       -1    1
    2     θ̇              rad/s    -8    8
    ====  =============  =======  ====  ===

    θ itself is never wrapped in the state (``env.state = (θ, θ̇)``); only the reward wraps.

    Actions
        ``Discrete(len(torques))``: action ``i`` applies ``u = clip(torques[i], -2, 2)``
        N m. Gymnasium's action is a continuous torque; it is discretised here because the
        paper's learner is a DQN. Torques outside ±2 are allowed and saturate exactly as
        Gymnasium's ``np.clip`` does (actuator limit, part of the physics).

    Dynamics
        Uniform rod, moment of inertia I = m l²/3 about the pivot, gravity torque
        (m g l/2) sin θ:

        .. math:: \ddot\theta = \frac{3g}{2l}\sin\theta + \frac{3}{m l^2}\,u

        so the mass only scales the torque term. Semi-implicit Euler, dt = 0.05 s:

        * ``version="v1"`` (Gymnasium Pendulum-v1): θ̇' = clip(θ̇ + θ̈ dt, -8, 8);
          θ' = θ + θ̇' dt.
        * ``version="v0"`` (gym <= 0.20 Pendulum-v0, the paper's): θ̇* = θ̇ + θ̈ dt;
          θ' = θ + θ̇* dt; θ̇' = clip(θ̇*, -8, 8).

        The two versions coincide on every step where |θ̇*| <= 8. When the speed clip is
        active v0 advances the angle with the UNCLIPPED speed θ̇* (faster than 8 rad/s),
        v1 with ±8. This matters mostly for the paper's short or light experts (large
        3g/(2l) or 3/(m l²)): under uniformly random actions (20 episodes, reset seeds
        0-19) the clip is active on 15 % of steps at l = 0.3 and 14 % at m = 0.1, on at
        most 5 % for the other experts and 1 % for the agent (measured with this class).

    Reward
        r = -(wrap(θ)² + 0.1 θ̇² + 0.001 u²), from the PRE-step state and the applied
        (clipped) torque, wrap(a) = ((a + π) mod 2π) - π with a floored modulo. For
        |θ̇| <= 8 it lies in [-(π² + 0.1·8² + 0.001·2²), 0] = [-16.2736044, 0].

    Start state
        (θ, θ̇) ~ U([-π, -1], [π, 1]) drawn with the env's own Generator in one
        ``uniform`` call, identical to Gymnasium's ``reset(seed=seed)``.

    Episode end
        Never terminates (``terminated`` is always False); truncates after ``max_steps``
        steps (Gymnasium's TimeLimit: 200). Calling ``step`` after the end raises until
        ``reset`` or a ``state`` assignment starts a new episode.

    Parameters
    ----------
    length : float, default 1.0
        Rod length l (m). Paper: agent 1, experts 0.3, 0.5, 1.2, 1.5, 1.7.
    mass : float, default 1.0
        Rod mass m (kg). Paper: agent 1, experts 0.1, 0.6, 1.2, 1.8, 2.0.
    gravity : float, default 10.0
        Gravitational acceleration g (m/s²); Gymnasium uses 10.0, not 9.81.
    torques : sequence of float, default (-2.0, -1.0, 0.0, 1.0, 2.0)
        Torque (N m) of each discrete action, before the ±2 saturation.
    max_steps : int, default 200
        Truncation horizon (paper Table 2: 200).
    version : {"v1", "v0"}, default "v1"
        Integrator order, see Dynamics.

    The physical parameters are read-only after construction; the derived coefficients
    3g/(2l) and 3/(m l²) are recomputed from them on every step, never cached.

    Examples
    --------
    >>> env = Pendulum(length=0.5, version="v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.dtype, obs.shape, env.n_actions
    (dtype('float64'), (3,), 5)
    >>> env.state = (math.pi, 0.0)              # hanging down, at rest
    >>> obs, reward, terminated, truncated, info = env.step(4)   # u = +2 N m
    >>> round(reward, 7), terminated, truncated
    (-9.8736044, False, False)
    """

    obs_dim = 3
    """Length of the observation vector."""
    STATE_NAMES = ("theta", "theta_dot")
    """Names of the components of ``state``."""
    RESET_HIGH = PENDULUM_RESET_HIGH
    """Start state: θ ~ U(−π, π) rad, θ̇ ~ U(−1, 1) rad/s."""

    def __init__(self, length=1.0, mass=1.0, gravity=10.0,
                 torques=(-2.0, -1.0, 0.0, 1.0, 2.0), max_steps=200, version="v1"):
        self._length = _positive_finite("length", length, "rod length in m")
        self._mass = _positive_finite("mass", mass, "rod mass in kg")
        self._gravity = _positive_finite("gravity", gravity, "m/s^2")
        self._torques = self._checked_torques(torques)
        self._max_steps = _positive_int("max_steps", max_steps)
        if not isinstance(version, str) or version not in PENDULUM_VERSIONS:
            raise ValueError(f"version must be one of {PENDULUM_VERSIONS}, got {version!r}")
        self._version = version
        self._v0 = version == "v0"
        self._init_episode()

    @staticmethod
    def _checked_torques(torques):
        what = "torques must be a non-empty sequence of finite numbers (N m)"
        if isinstance(torques, (str, bytes)) or not hasattr(torques, "__len__"):
            raise TypeError(f"{what}, got {torques!r}")
        if len(torques) == 0:
            raise ValueError(f"{what}, got {torques!r}")
        out = []
        for i, u in enumerate(torques):
            if not _is_real(u):
                raise TypeError(f"{what}, got torques[{i}]={u!r} of type {type(u).__name__}")
            if not math.isfinite(float(u)):
                raise ValueError(f"{what}, got torques[{i}]={u!r}")
            out.append(float(u))
        return tuple(out)

    length = property(lambda self: self._length, _read_only("Pendulum", "length"),
                      doc="Rod length l (m).")
    mass = property(lambda self: self._mass, _read_only("Pendulum", "mass"),
                    doc="Rod mass m (kg).")
    gravity = property(lambda self: self._gravity, _read_only("Pendulum", "gravity"),
                       doc="Gravitational acceleration g (m/s²).")
    torques = property(lambda self: self._torques, _read_only("Pendulum", "torques"),
                       doc="Requested torque of each action (N m), before saturation.")
    max_steps = property(lambda self: self._max_steps, _read_only("Pendulum", "max_steps"),
                         doc="Truncation horizon (steps).")
    version = property(lambda self: self._version, _read_only("Pendulum", "version"),
                       doc='Integrator order, "v0" or "v1".')

    @property
    def n_actions(self):
        """Number of discrete actions, ``len(torques)``."""
        return len(self._torques)

    @property
    def gravity_coefficient(self):
        """3g/(2l) (1/s²): θ̈ per unit sin θ, from the current parameters."""
        return 3.0 * self._gravity / (2.0 * self._length)

    @property
    def torque_coefficient(self):
        """3/(m l²) (1/(kg m²)): θ̈ per N m of torque, from the current parameters."""
        return 3.0 / (self._mass * (self._length * self._length))

    @staticmethod
    def _observe(state):
        theta, theta_dot = state
        return np.array((math.cos(theta), math.sin(theta), theta_dot))

    def step(self, action):
        """Apply torque ``torques[action]`` (saturated at ±2 N m) for dt = 0.05 s.

        Returns ``(obs, reward, terminated, truncated, info)`` with ``obs`` of shape (3,),
        ``reward`` a float in [-16.2736044, 0] (for |θ̇| <= 8), ``terminated`` always False.
        """
        n_actions = len(self._torques)
        if type(action) is not int or not 0 <= action < n_actions:
            action = _checked_action(action, n_actions)
        if self._done:
            self._refuse_step(action)
        theta, theta_dot = self._state
        length = self._length
        u = self._torques[action]
        # actuator saturation, np.clip(u, -2, 2) as in Gymnasium; branches cost ~20 ns,
        # min(max(...)) ~190 ns (timeit, Python 3.11)
        if u > PENDULUM_MAX_TORQUE:
            u = PENDULUM_MAX_TORQUE
        elif u < -PENDULUM_MAX_TORQUE:
            u = -PENDULUM_MAX_TORQUE
        wrapped = (theta + math.pi) % (2.0 * math.pi) - math.pi
        cost = (wrapped * wrapped + PENDULUM_SPEED_COST * (theta_dot * theta_dot)
                + PENDULUM_TORQUE_COST * (u * u))
        # θ̈ = 3g/(2l) sin θ + 3/(m l²) u (uniform rod about its end); the coefficients
        # are those of the properties, recomputed here from the parameters
        theta_acc = (3.0 * self._gravity / (2.0 * length) * math.sin(theta)
                     + 3.0 / (self._mass * (length * length)) * u)
        unclipped = theta_dot + theta_acc * PENDULUM_DT
        if unclipped > PENDULUM_MAX_SPEED:
            new_theta_dot = PENDULUM_MAX_SPEED
        elif unclipped < -PENDULUM_MAX_SPEED:
            new_theta_dot = -PENDULUM_MAX_SPEED
        else:
            new_theta_dot = unclipped
        # v1 moves the angle with the clipped speed, v0 (old gym) with the unclipped one
        new_theta = theta + (unclipped if self._v0 else new_theta_dot) * PENDULUM_DT
        self._state = (new_theta, new_theta_dot)
        self._elapsed += 1
        truncated = self._elapsed >= self._max_steps
        if truncated:
            self._done = True
            self._ended_how = "truncated"
        obs = np.array((math.cos(new_theta), math.sin(new_theta), new_theta_dot))
        return obs, -cost, False, truncated, {}

    def __repr__(self):
        return (f"Pendulum(length={self._length!r}, mass={self._mass!r}, "
                f"gravity={self._gravity!r}, torques={self._torques!r}, "
                f"max_steps={self._max_steps!r}, version={self._version!r})")


# ----------------------------------------------------------------------------------------
# CartPole
# ----------------------------------------------------------------------------------------

class CartPole(_EpisodeMixin):
    r"""Cart-pole balancing (Barto, Sutton & Anderson [14]; Gym/Gymnasium CartPole [12], [13]).

    A pole is hinged on a cart that moves on a frictionless track; pushing the cart left or
    right must keep the pole upright and the cart on the track. ``θ = 0`` is upright and
    positive θ leans towards +x.

    Observation, float64 array of shape (4,) (Gymnasium returns float32; same values),
    equal to ``env.state``

    ====  ======================  =====  ===========================================
    Num   Observation             Unit   Range while the episode runs
    ====  ======================  =====  ===========================================
    0     cart position x         m      [-2.4, 2.4]
    1     cart velocity ẋ         m/s    unbounded
    2     pole angle θ            rad    [-0.2094, 0.2094] (±12°)
    3     pole angular rate θ̇     rad/s  unbounded
    ====  ======================  =====  ===========================================

    Actions
        ``Discrete(2)``: 0 pushes the cart with F = -10 N, 1 with F = +10 N. There is no
        "no push" action.

    Dynamics
        With l the HALF pole length, M = m_c + m_p (``total_mass``) and m_p l
        (``polemass_length``):

        .. math::

            t = \frac{F + m_p l \dot\theta^2 \sin\theta}{M}, \qquad
            \ddot\theta = \frac{g\sin\theta - t\cos\theta}
                               {l\,(4/3 - m_p\cos^2\theta / M)}, \qquad
            \ddot x = t - \frac{m_p l\,\ddot\theta\cos\theta}{M}.

        Explicit Euler, tau = 0.02 s, positions with the OLD velocities:
        x += tau ẋ; ẋ += tau ẍ; θ += tau θ̇; θ̇ += tau θ̈.

    Reward
        1.0 on every step, the terminating one included; an episode's return equals its
        length, in [1, max_steps].

    Start state
        (x, ẋ, θ, θ̇) ~ U(-0.05, 0.05)⁴, one ``uniform(size=4)`` draw with the env's own
        Generator, identical to Gymnasium's ``reset(seed=seed)``.

    Episode end
        Terminated when |x| > 2.4 or |θ| > 12° (strict, on the new state). Truncated when
        ``max_steps`` steps have run (CartPole-v0, the paper's: 200; v1: 500); both flags
        can be True on the same step, as with Gymnasium's TimeLimit. Calling ``step``
        after the end raises (Gymnasium only warns) until ``reset`` or a ``state``
        assignment starts a new episode.

    Parameters
    ----------
    length : float, default 0.5
        HALF the pole length l (m), pivot to centre of mass (Gymnasium's ``length``).
        Paper: agent 0.5, experts 0.1, 0.3, 1.2, 1.5, 2.0.
    masscart : float, default 1.0
        Cart mass m_c (kg). Paper: agent 1, experts 0.001, 0.5, 2.1, 5.0, 8.0.
    masspole : float, default 0.1
        Pole mass m_p (kg).
    gravity : float, default 9.8
        Gravitational acceleration g (m/s²).
    max_steps : int, default 200
        Truncation horizon (paper Table 2 and CartPole-v0: 200).

    Notes
    -----
    Stale-attribute pitfall of Gymnasium's ``CartPoleEnv``: it computes ``total_mass`` and
    ``polemass_length`` once in ``__init__``. Assigning ``env.unwrapped.length`` afterwards
    changes only the denominator of θ̈ (``polemass_length`` keeps the old length);
    assigning ``env.unwrapped.masscart`` changes nothing at all (masscart is read only
    through ``total_mass``); assigning on the wrapper returned by ``gym.make`` sets an
    attribute of the wrapper that the physics never reads (all three checked with
    Gymnasium 1.4). Here the parameters are read-only and ``total_mass`` /
    ``polemass_length`` are recomputed from them on every step.

    With ``masscart=0.001`` (a paper expert) one push from the zero state changes θ̇ by
    11.5 rad/s, and every action sequence terminates at step 2 (θ = ±0.23 rad > 12°;
    exhaustive search, ``test_cartpole_masscart_0001_no_sequence_survives_past_step_2``),
    so that expert's demonstration is two states long.

    Examples
    --------
    >>> env = CartPole(masscart=0.001)
    >>> obs, info = env.reset(seed=0)
    >>> env.state = (0.0, 0.0, 0.0, 0.0)
    >>> obs, reward, terminated, truncated, info = env.step(1)
    >>> terminated, reward, env.elapsed_steps
    (False, 1.0, 1)
    """

    obs_dim = 4
    """Length of the observation vector."""
    STATE_NAMES = ("x", "x_dot", "theta", "theta_dot")
    """Names of the components of ``state``."""
    RESET_HIGH = np.full(4, CARTPOLE_RESET_HIGH)
    """Start state: each component ~ U(−0.05, 0.05)."""
    n_actions = 2
    """Number of discrete actions (push left, push right)."""

    def __init__(self, length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, max_steps=200):
        self._length = _positive_finite("length", length, "HALF pole length in m")
        self._masscart = _positive_finite("masscart", masscart, "cart mass in kg")
        self._masspole = _positive_finite("masspole", masspole, "pole mass in kg")
        self._gravity = _positive_finite("gravity", gravity, "m/s^2")
        self._max_steps = _positive_int("max_steps", max_steps)
        self._init_episode()

    length = property(lambda self: self._length, _read_only("CartPole", "length"),
                      doc="HALF the pole length l (m).")
    masscart = property(lambda self: self._masscart, _read_only("CartPole", "masscart"),
                        doc="Cart mass m_c (kg).")
    masspole = property(lambda self: self._masspole, _read_only("CartPole", "masspole"),
                        doc="Pole mass m_p (kg).")
    gravity = property(lambda self: self._gravity, _read_only("CartPole", "gravity"),
                       doc="Gravitational acceleration g (m/s²).")
    max_steps = property(lambda self: self._max_steps, _read_only("CartPole", "max_steps"),
                         doc="Truncation horizon (steps).")

    @property
    def total_mass(self):
        """M = m_c + m_p (kg), from the current parameters."""
        return self._masspole + self._masscart

    @property
    def polemass_length(self):
        """m_p l (kg m), from the current parameters."""
        return self._masspole * self._length

    @staticmethod
    def _observe(state):
        return np.array(state)

    def step(self, action):
        """Push the cart with F = ±10 N for tau = 0.02 s.

        Returns ``(obs, reward, terminated, truncated, info)`` with ``obs`` of shape (4,)
        and ``reward`` = 1.0.
        """
        if type(action) is not int or not 0 <= action < 2:
            action = _checked_action(action, 2)
        if self._done:
            self._refuse_step(action)
        x, x_dot, theta, theta_dot = self._state
        masspole = self._masspole
        length = self._length
        # derived quantities recomputed from the parameters on every step (never cached:
        # Gymnasium's pitfall); same expressions as the properties, inlined because a
        # property call costs ~70 ns against ~20 ns (timeit)
        total_mass = masspole + self._masscart
        polemass_length = masspole * length
        force = CARTPOLE_FORCE_MAG if action == 1 else -CARTPOLE_FORCE_MAG
        cos_t = math.cos(theta)
        sin_t = math.sin(theta)
        temp = (force + polemass_length * (theta_dot * theta_dot) * sin_t) / total_mass
        theta_acc = (self._gravity * sin_t - cos_t * temp) / (
            length * (4.0 / 3.0 - masspole * (cos_t * cos_t) / total_mass))
        x_acc = temp - polemass_length * theta_acc * cos_t / total_mass
        # explicit Euler: every position update uses the pre-step velocity
        x = x + CARTPOLE_TAU * x_dot
        x_dot = x_dot + CARTPOLE_TAU * x_acc
        theta = theta + CARTPOLE_TAU * theta_dot
        theta_dot = theta_dot + CARTPOLE_TAU * theta_acc
        self._state = (x, x_dot, theta, theta_dot)
        self._elapsed += 1
        terminated = (x < -CARTPOLE_X_THRESHOLD or x > CARTPOLE_X_THRESHOLD
                      or theta < -CARTPOLE_THETA_THRESHOLD
                      or theta > CARTPOLE_THETA_THRESHOLD)
        truncated = self._elapsed >= self._max_steps
        if terminated or truncated:
            self._done = True
            self._ended_how = "terminated" if terminated else "truncated"
        return np.array((x, x_dot, theta, theta_dot)), CARTPOLE_REWARD, terminated, \
            truncated, {}

    def __repr__(self):
        return (f"CartPole(length={self._length!r}, masscart={self._masscart!r}, "
                f"masspole={self._masspole!r}, gravity={self._gravity!r}, "
                f"max_steps={self._max_steps!r})")


# ----------------------------------------------------------------------------------------
# Registry
# ----------------------------------------------------------------------------------------

_REGISTRY = MappingProxyType({"Pendulum": Pendulum, "CartPole": CartPole})


def make(name, **params):
    """Construct ``Pendulum`` or ``CartPole`` by name with constructor keyword ``params``.

    Parameters
    ----------
    name : {"Pendulum", "CartPole"}
    **params
        Keyword arguments of the chosen constructor (validated there).

    Examples
    --------
    >>> make("CartPole", **PAPER_EXPERTS["CartPole"]["agent"])
    CartPole(length=0.5, masscart=1.0, masspole=0.1, gravity=9.8, max_steps=200)
    """
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"name must be one of {tuple(_REGISTRY)}, got {name!r}")
    return _REGISTRY[name](**params)


def expert_params(name, varied):
    """Constructor kwargs of the five experts of Table 1 that vary parameter ``varied``.

    Each expert is the agent's parameter dict with the key ``varied`` replaced by one
    value from ``PAPER_EXPERTS[name]["experts"][varied]``.

    Parameters
    ----------
    name : {"Pendulum", "CartPole"}
    varied : str
        "length" or "mass" for Pendulum; "length" or "masscart" for CartPole.

    Returns
    -------
    tuple of dict, length 5, in the order of Table 1.

    Examples
    --------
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
