"""One run of the experiment [1]: a DQN trained on episode-end imitation rewards, or a control.

smmotil.py holds the optimal-transport rewards; this file composes them with envs.py (the
dynamics) and dqn_numpy.py (the learner) into one run, read top-down: the config, the
plain-data description of a run (`run_spec`), the run itself (`run`), and the task the
sweep saves (`make_task`). A run executes this file, envs.py and dqn_numpy.py, and
smmotil.py for the imitation methods: `code_files` names exactly those, and a saved run is
reused only while their code is unchanged (docs/SWEEP.md).

Paper map (section -> function)
    Sec. 3.3: a DQN on episode-end imitation rewards    -> imitate, run
    Figure 3's reference curves (not in the paper)      -> control

References: [1] I. Sebag, S. Cohen, M. P. Deisenroth, On Combining Expert Demonstrations in
Imitation Learning via Optimal Transport, arXiv:2307.10810 (the others as in the README).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

import dqn_numpy
import envs
import smmotil
from experiment import experts, sweep

METHODS = ("scotil", "smmotil")
"""The two imitation methods compared by the paper (Sec. 3.1 and 3.2)."""
CONTROLS = ("true_reward", "constant", "random", "true_reward_matched")
"""Reference curves without which Figure 3 cannot be read (not in the paper); see control."""
RUN_KINDS = METHODS + CONTROLS
"""Every kind of run, in the order that seeds their random streams."""
GREEDY_SEEDS = (10_000, 10_001, 10_002)
"""Reset seeds of the final agent's greedy episodes, recorded with every imitation run (the
same start states for every run, so the targets study compares like with like)."""


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """Everything an imitation or control run depends on besides (setting, method, seed)."""

    episodes: int = 300
    """Training episodes per run (paper: not given; Figure 3's x axis)."""
    n_directions: int = 50
    """K, fresh directions drawn every episode (paper appendix: 50 projections)."""
    reward_alpha: float = smmotil.REWARD_ALPHA
    """α of r = α·exp(−β·n·c): the reward of a state that matches exactly (not in the paper)."""
    reward_beta: float = smmotil.REWARD_BETA
    """β of r = α·exp(−β·n·c); n·c is a squared projected gap in standardised units."""
    reward_transform: str = "exp"
    """Cost -> reward: "exp" (α·exp(−β·n·c)) or "negative" (−n·c); see smmotil.cost_to_reward."""
    smmotil_part: str = "agent"
    """Which SMMOTIL per-state cost becomes the reward: "agent" or "tuple" (the ablation)."""
    scotil_atoms: int = 200
    """Atoms of SCOTIL's subsampled expert measure (paper Sec. 3.1: t, the episode length)."""
    scotil_exact_pool: bool = False
    """Ablation: match the whole concatenated pool instead of a subsample (not the paper)."""
    expert_weights: str | None = None
    """Experts' weights λ: "length" or "equal" for both methods, None for each method's paper
    weights (smmotil.PAPER_WEIGHTS); a run's spec names them only where they differ from those."""
    constant_reward: float = 0.6
    """Per-step reward of the constant control: about the mean imitation reward per step of
    the full run (`mean_imitation_reward_per_step` in figures/summary.json)."""
    moving_window: int = 10
    """Episodes in the moving average of the true return plotted in Figure 3 (<= episodes;
    this default shortens to a shorter run)."""
    final_window: int = 30
    """Last episodes whose mean true return is a run's final score (<= episodes; this
    default shortens to a shorter run)."""
    pendulum_version: str = "v0"
    """Pendulum dynamics for the agent; the paper used gym's Pendulum-v0."""
    bootstrap_samples: int = 10000
    """Resamples of the bootstrap confidence intervals."""
    confidence: float = 0.95
    """Level of those intervals."""
    dqn: object = None
    """A dqn_numpy.DQNConfig for the learner (None: its defaults); `seed` is set per run."""

    def __post_init__(self):
        for name in ("episodes", "n_directions", "scotil_atoms", "moving_window",
                     "final_window", "bootstrap_samples"):
            sweep.check_int(name, getattr(self, name), 1)
        for name in ("reward_alpha", "reward_beta", "constant_reward", "confidence"):
            sweep.check_real(name, getattr(self, name))
        if self.reward_alpha <= 0:
            raise ValueError(f"reward_alpha must be > 0, got {self.reward_alpha!r}")
        if self.reward_beta < 0:
            raise ValueError(f"reward_beta must be >= 0, got {self.reward_beta!r}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence!r}")
        for name in ("final_window", "moving_window"):  # a default window fits a short run
            if getattr(self, name) == getattr(ExperimentConfig, name) > self.episodes:
                object.__setattr__(self, name, self.episodes)
            if getattr(self, name) > self.episodes:
                raise ValueError(f"{name} must be <= episodes ({self.episodes}), got "
                                 f"{getattr(self, name)}; lower {name} or raise episodes")
        sweep.check_choice("reward_transform", self.reward_transform, ("exp", "negative"))
        sweep.check_choice("smmotil_part", self.smmotil_part, ("agent", "tuple"))
        if self.expert_weights is not None:
            sweep.check_choice("expert_weights", self.expert_weights, ("length", "equal"))
        if self.expert_weights == "equal" and self.scotil_exact_pool:
            raise ValueError("expert_weights='equal' needs scotil_exact_pool=False (the exact pool "
                             "weighs by length), got scotil_exact_pool=True")
        sweep.check_choice("pendulum_version", self.pendulum_version, envs.PENDULUM_VERSIONS)
        if not isinstance(self.scotil_exact_pool, bool):
            raise TypeError(f"scotil_exact_pool must be a bool, got {self.scotil_exact_pool!r}")
        if self.dqn is not None and not isinstance(self.dqn, dqn_numpy.DQNConfig):
            raise TypeError(f"dqn must be a dqn_numpy.DQNConfig or None, got "
                            f"{type(self.dqn).__name__}")

    def dqn_config(self, seed, **overrides):
        """The learner's config of one run: `dqn` (or the defaults) with `seed` set."""
        base = dqn_numpy.DQNConfig() if self.dqn is None else self.dqn
        return dataclasses.replace(base, seed=seed, **overrides)


# ---------------------------------------------------------------------------------------
# One run (paper Sec. 3.3): a DQN on pseudo-rewards computed at the end of each episode
# ---------------------------------------------------------------------------------------
def run_spec(group, method, seed, config, expert_set=None):
    """Everything one run reads, as plain data: `run` reads nothing else, so the digest of
    this dict (with the code of `code_files`) decides when a saved run is reused.

    `group` is a setting for the imitation methods and an environment name for the
    controls (they live on the agent's dynamics, shared by both settings of an env).
    ``spec["params"]`` are the env's constructor keywords: the agent's Table 1 parameters,
    and for Pendulum the config's step order.
    """
    env_name = experts.SETTINGS[group][0] if method in METHODS else group
    params = dict(envs.PAPER_EXPERTS[env_name]["agent"])
    if env_name == "Pendulum":
        params["version"] = config.pendulum_version
    spec = {"group": group, "method": method, "seed": seed, "episodes": config.episodes,
            "env": env_name, "params": params}
    if method != "random":
        dqn = config.dqn_config(seed, keep_best=False, eval_every=0)
        if method == "true_reward_matched":  # the true reward at the imitation rewards' scale
            dqn = dataclasses.replace(dqn, reward_scale=dqn.reward_scale * config.constant_reward)
        spec["dqn"] = dataclasses.asdict(dqn)
    if method in METHODS:
        spec["reward"] = {"n_directions": config.n_directions, "alpha": config.reward_alpha,
                          "beta": config.reward_beta, "transform": config.reward_transform}
        if method == "scotil":
            spec["reward"]["scotil_atoms"] = config.scotil_atoms
            spec["reward"]["scotil_exact_pool"] = config.scotil_exact_pool
        else:
            spec["reward"]["smmotil_part"] = config.smmotil_part
        if config.expert_weights not in (None, smmotil.PAPER_WEIGHTS[method]):  # the paper's add no
            spec["reward"]["expert_weights"] = config.expert_weights  # key: one spec for those runs
        spec["demos"] = expert_set.digest()
    if method == "constant":
        spec["constant_reward"] = config.constant_reward
    return spec


def run(spec, demonstrations=None):
    """Train (or, for "random", play) the run that `spec` describes. Returns (history, agent).

    The environment reward never reaches an imitator: it is recorded in
    ``history["return"]`` for evaluation only. No greedy checkpoint is selected: Figure 3
    plots the training curve, and the agent returned is the last one.
    """
    method, seed = spec["method"], spec["seed"]
    env = envs.make(spec["env"], **spec["params"])
    rng = np.random.default_rng(np.random.SeedSequence([seed, RUN_KINDS.index(method)]))
    if method == "random":
        episodes = [dqn_numpy.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                                      int(rng.integers(2**31))) for _ in range(spec["episodes"])]
        return {"return": np.array([total for _, total in episodes]),
                "length": np.array([len(states) for states, _ in episodes], dtype=np.int64)}, None
    reward_fn = None
    if method in METHODS:  # rng: SCOTIL's subsample; train passes the directions' stream
        reward_fn = smmotil.imitation_reward_fn(method, list(demonstrations), rng,
                                                **spec["reward"])
    elif method == "constant":
        value = spec["constant_reward"]

        def reward_fn(next_observations, rng=None):
            return np.full(len(next_observations), value)
    config = dqn_numpy.DQNConfig.from_dict(spec["dqn"])
    return dqn_numpy.train(env, config, spec["episodes"], reward_fn=reward_fn)


def imitate(method, setting, seed, config=None, expert_set=None):
    """Train an agent on the agent's dynamics from the imitation rewards of `method` alone
    (smmotil.imitation_reward_fn with the config's reward fields). Returns (history, agent)."""
    sweep.check_choice("method", method, METHODS)
    sweep.check_choice("setting", setting, experts.SETTINGS)
    config = ExperimentConfig() if config is None else config
    expert_set = experts.load_experts(setting) if expert_set is None else expert_set
    check_expert_sets({setting: expert_set}, [setting])
    spec = run_spec(setting, method, sweep.check_int("seed", seed, 0), config, expert_set)
    return run(spec, expert_set.states)


def control(kind, env_name, seed, config=None):
    """One control run on the agent's dynamics. Returns its history.

    - ``"true_reward"``: the same DQN trained on the environment's reward (upper reference).
    - ``"constant"``: the same DQN given ``config.constant_reward`` on every step, a reward
      with no information about the experts. On CartPole it is a survival bonus that alone
      solves the task; on Pendulum it carries no signal at all.
    - ``"random"``: uniformly random actions (lower reference).
    - ``"true_reward_matched"``: the true reward scaled by ``config.constant_reward``, the
      mean scale of the imitation rewards (on CartPole, +1 per step, this is the constant
      control exactly); stats.summarize normalises by the better of the two true-reward runs.
    """
    sweep.check_choice("kind", kind, CONTROLS)
    sweep.check_choice("env_name", env_name, envs.PAPER_EXPERTS)
    config = ExperimentConfig() if config is None else config
    return run(run_spec(env_name, kind, sweep.check_int("seed", seed, 0), config))[0]


def run_task(spec, demonstrations=None):
    """What the sweep runs and saves: the run's history, its wall time, and for the
    imitation methods the final agent's greedy episodes from GREEDY_SEEDS (their states
    concatenated in "greedy_states", their lengths in "greedy_lengths")."""
    start = time.perf_counter()
    history, agent = run(spec, demonstrations)
    keep = {"return": np.float64, "length": np.int64, "imitation_return": np.float64}
    out = {k: np.asarray(history[k], dtype=keep[k]) for k in keep if k in history}
    if spec["method"] in METHODS:
        env = envs.make(spec["env"], **spec["params"])
        episodes = [dqn_numpy.rollout(env, agent.greedy_action, s)[0] for s in GREEDY_SEEDS]
        out["greedy_states"] = np.concatenate(episodes)
        out["greedy_lengths"] = np.array([len(e) for e in episodes], dtype=np.int64)
    out["seconds"] = np.array(time.perf_counter() - start)
    return out


def code_files(method):
    """The source files a run of `method` executes: this file, envs.py, dqn_numpy.py, and
    smmotil.py for the imitation methods (the controls never call it)."""
    modules = (envs, dqn_numpy, smmotil) if method in METHODS else (envs, dqn_numpy)
    return [Path(__file__), *(Path(m.__file__) for m in modules)]


def make_task(group, method, seed, config, expert_set=None, name=None, code=None):
    """The sweep.Task of one run: its spec, the digests of its code, the arrays it saves.
    `name` replaces the file-name prefix's group (a study's variant of a setting); `code`
    is ``sweep.code_digests(code_files(method))`` when a sweep has computed it once for
    all its tasks (default: computed here)."""
    spec = run_spec(group, method, seed, config, expert_set)
    n, obs_dim = config.episodes, envs.make(spec["env"]).obs_dim
    arrays = {"return": ("float64", (n,)), "length": ("int64", (n,)), "seconds": ("float64", ())}
    if method in METHODS:
        arrays["imitation_return"] = ("float64", (n,))
        arrays["greedy_states"] = ("float64", (None, obs_dim))
        arrays["greedy_lengths"] = ("int64", (len(GREEDY_SEEDS),))
    demos = None if expert_set is None or method not in METHODS else expert_set.states
    return sweep.Task(f"{name or group}__{method}__seed{seed:03d}", run_task, (spec, demos),
                      spec, sweep.code_digests(code_files(method)) if code is None else code,
                      arrays)


def final_score(history, config, key="return"):
    """A run's final score: the mean of ``history[key]`` (the true return per episode, or
    another per-episode array) over its last ``config.final_window`` episodes."""
    return float(np.mean(history[key][-config.final_window:]))


def final_note(config):
    """The progress line's note on a finished run: its final score."""
    return lambda arrays: f"final return {final_score(arrays, config):.1f}"


def check_expert_sets(expert_sets, settings):
    """Each setting has an ExpertSet of that setting, with Table 1's count and dimension."""
    if not isinstance(expert_sets, dict):
        raise TypeError(f"expert_sets must be a dict setting -> ExpertSet, got "
                        f"{type(expert_sets).__name__}")
    for s in settings:
        if s not in expert_sets:
            raise ValueError(f"expert_sets has no demonstrations for {s!r}; it has "
                             f"{sorted(expert_sets)}")
        e = expert_sets[s]
        if not isinstance(e, experts.ExpertSet):
            raise TypeError(f"expert_sets[{s!r}] must be an ExpertSet, got {type(e).__name__}")
        n, obs_dim = len(experts.expert_params(s)), envs.make(experts.SETTINGS[s][0]).obs_dim
        if e.setting != s or len(e.states) != n or any(
                np.ndim(x) != 2 or np.shape(x)[1] != obs_dim for x in e.states):
            raise ValueError(f"expert_sets[{s!r}] must hold the {n} demonstrations of {s!r} "
                             f"((T, {obs_dim}) arrays), got those of {e.setting!r} with "
                             f"shapes {[np.shape(x) for x in e.states]}")
