"""The experiment of the paper [1]: Table 1 experts, SCOTIL vs SMMOTIL imitation, Figure 3.

smmotil.py holds the optimal-transport rewards; this file composes them with envs.py (the
dynamics) and dqn_numpy.py (the learner) into the paper's experiment, and adds what is needed
to read its result honestly: controls, per-seed statistics, and a sweep that resumes.

Paper map (section -> function)
    Sec. 4, Table 1: experts and their demonstrations -> train_expert, ensure_experts
    Sec. 3.3: a DQN on episode-end imitation rewards    -> imitate (controls: control)
    Figure 3: 4 panels x 10 seeds, mean +- std          -> run_experiment, plot_figure3
    "SMMOTIL's mean rewards are constantly higher"     -> summarize (bootstrap interval)
    command line                                       -> main

Run:  python reproduce.py --quick     (3 seeds x 100 episodes, into results/quick)
      python reproduce.py             (the full reproduction; writes figures/)
Test: python -m pytest -q --doctest-modules test_smmotil.py smmotil.py envs.py dqn_numpy.py reproduce.py benchmarks.py

References: [1] I. Sebag, S. Cohen, M. P. Deisenroth, On Combining Expert Demonstrations in
Imitation Learning via Optimal Transport, arXiv:2307.10810 (the others as in the README).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import hashlib
import json
import math
import numbers
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import dqn_numpy
import envs
import smmotil

REPO_DIR = Path(__file__).resolve().parent
"""Folder of this file: every default path hangs off it, never off the working directory."""
DATA_DIR = REPO_DIR / "data"
"""Cached expert demonstrations (committed)."""
RESULTS_DIR = REPO_DIR / "results"
"""Per-run result files and the summaries of every sweep but the full one (not committed)."""
FIGURES_DIR = REPO_DIR / "figures"
"""The committed figures and summary of the full default reproduction."""

SETTINGS = {
    "pendulum-length": ("Pendulum", "length"),
    "pendulum-mass": ("Pendulum", "mass"),
    "cartpole-length": ("CartPole", "length"),
    "cartpole-mass": ("CartPole", "masscart"),
}
"""The four panels of Figure 3: setting -> (environment, parameter varied in Table 1)."""
METHODS = ("scotil", "smmotil")
"""The two imitation methods compared by the paper (Sec. 3.1 and 3.2)."""
CONTROLS = ("true_reward", "constant", "random", "true_reward_matched")
"""Reference curves without which Figure 3 cannot be read (not in the paper); see control."""
RUN_KINDS = METHODS + CONTROLS


# ---------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ExpertConfig:
    """How the experts of Table 1 are trained and their demonstrations recorded."""

    episodes: int = 400
    """Training episodes per expert; the best greedy checkpoint is kept (paper: not given)."""
    seeds: tuple = (0, 1)
    """One DQN per seed is trained and the best by greedy evaluation kept (not in the paper)."""
    eval_episodes: int = 10
    """Greedy episodes that measure the expert's return (reported, not used to select)."""
    demo_seed: int = 2021
    """Reset seed of the one recorded demonstration (paper: one demonstration per expert)."""
    pendulum_version: str = "v0"
    """Pendulum dynamics; the paper used gym's Pendulum-v0 (see envs.Pendulum)."""

    def __post_init__(self):
        _check_int(self.episodes, "episodes", 1)
        _check_int(self.eval_episodes, "eval_episodes", 1)
        _check_int(self.demo_seed, "demo_seed", 0)
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise TypeError(f"seeds must be a non-empty tuple of ints, got {self.seeds!r}")
        _check_seeds(self.seeds, "seeds")
        _check_choice(self.pendulum_version, "pendulum_version", envs.PENDULUM_VERSIONS)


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
    constant_reward: float = 0.6
    """Per-step reward of the constant control: about the mean imitation reward per step of
    the full run (`mean_imitation_reward_per_step` in figures/summary.json)."""
    moving_window: int = 10
    """Episodes in the moving average of the true return plotted in Figure 3."""
    final_window: int = 30
    """Last episodes whose mean true return is a run's final score."""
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
            _check_int(getattr(self, name), name, 1)
        for name in ("reward_alpha", "reward_beta", "constant_reward", "confidence"):
            _check_real(getattr(self, name), name)
        if self.reward_alpha <= 0 or self.reward_beta < 0:
            raise ValueError(f"reward_alpha must be > 0 and reward_beta >= 0, got "
                             f"{self.reward_alpha!r} and {self.reward_beta!r}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence!r}")
        for name in ("final_window", "moving_window"):
            if getattr(self, name) > self.episodes:
                raise ValueError(f"{name} must be <= episodes ({self.episodes}), got "
                                 f"{getattr(self, name)}; lower {name} or raise episodes")
        _check_choice(self.reward_transform, "reward_transform", ("exp", "negative"))
        _check_choice(self.smmotil_part, "smmotil_part", ("agent", "tuple"))
        _check_choice(self.pendulum_version, "pendulum_version", envs.PENDULUM_VERSIONS)
        if not isinstance(self.scotil_exact_pool, bool):
            raise TypeError(f"scotil_exact_pool must be a bool, got {self.scotil_exact_pool!r}")
        if self.dqn is not None and not isinstance(self.dqn, dqn_numpy.DQNConfig):
            raise TypeError(f"dqn must be a dqn_numpy.DQNConfig or None, got "
                            f"{type(self.dqn).__name__}")

    def dqn_config(self, seed, **overrides):
        """The learner's config of one run: `dqn` (or the defaults) with `seed` set."""
        base = dqn_numpy.DQNConfig() if self.dqn is None else self.dqn
        return dataclasses.replace(base, seed=seed, **overrides)


def _check_int(value, name, minimum):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int >= {minimum}, got {value!r} "
                        f"({type(value).__name__})")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def _check_real(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise TypeError(f"{name} must be a finite real number, got {value!r}")


def _check_choice(value, name, allowed):
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def _check_names(values, name, allowed):
    """A non-empty list of distinct names from `allowed` (a lone string is refused)."""
    if isinstance(values, (str, bytes)) or not isinstance(values, (list, tuple)):
        raise TypeError(f"{name} must be a list of names from {list(allowed)}, got {values!r}")
    for v in values:
        _check_choice(v, name, allowed)
    if not values or len(set(values)) != len(values):
        raise ValueError(f"{name} must be non-empty and without repeats, got {list(values)}")
    return list(values)


def _check_seeds(seeds, name="seeds"):
    """An int n (seeds 0..n-1) or a list/tuple of distinct ints >= 0, as a list."""
    if isinstance(seeds, numbers.Integral) and not isinstance(seeds, bool):
        return list(range(_check_int(seeds, name, 1)))
    if not isinstance(seeds, (list, tuple, range)):
        raise TypeError(f"{name} must be an int >= 1 or a list of distinct ints >= 0, got "
                        f"{seeds!r} ({type(seeds).__name__})")
    seeds = [_check_int(s, name, 0) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"{name} must be non-empty and without repeats (a repeated seed "
                         f"would be counted twice), got {seeds}")
    return seeds


def _make_env(env_name, params, pendulum_version):
    """One environment of the experiment, with the chosen Pendulum step order."""
    if env_name == "Pendulum":
        return envs.make(env_name, version=pendulum_version, **params)
    return envs.make(env_name, **params)


def expert_params(setting):
    """Constructor parameters of the five experts of one setting (Table 1, via envs)."""
    return envs.expert_params(*SETTINGS[_check_choice(setting, "setting", SETTINGS)])


# ---------------------------------------------------------------------------------------
# Experts (paper Sec. 4: "we gather diverse optimal expert demonstrations ... using a DQN")
# ---------------------------------------------------------------------------------------
def train_expert(env_name, params, config=None):
    """Train one expert DQN on its own dynamics and true reward; record its demonstration.

    Each of ``config.seeds`` trains a DQN that keeps the best greedy checkpoint found
    during training (dqn_numpy.train); the seed whose agent evaluates best is kept, so the
    expert is as good as it gets within that budget. The demonstration is one greedy
    episode from ``reset(seed=config.demo_seed)``: the next observations s_1..s_T, the
    states an agent's reward sees.

    Returns
    -------
    states : ndarray, shape (T, obs_dim)
    meta : dict
        Parameters, training seed, greedy evaluation return, demonstration return and
        length, training wall time.
    """
    config = ExpertConfig() if config is None else config
    start = time.perf_counter()
    env = _make_env(env_name, params, config.pendulum_version)
    eval_env = _make_env(env_name, params, config.pendulum_version)
    best = None
    for seed in config.seeds:
        _, agent = dqn_numpy.train(env, dqn_numpy.DQNConfig(seed=seed), config.episodes,
                                   eval_env=eval_env)
        returns = dqn_numpy.evaluate(agent, eval_env, config.eval_episodes,
                                     seed=config.demo_seed + 1)
        if best is None or returns.mean() > best[2].mean():
            best = (seed, agent, returns)
    seed, agent, returns = best
    states, demo_return = dqn_numpy.rollout(eval_env, agent.greedy_action, config.demo_seed)
    meta = {
        "env": env_name, "params": dict(params), "train_seed": seed,
        "seeds_tried": list(config.seeds), "train_episodes": config.episodes,
        "eval_return_mean": float(np.mean(returns)), "eval_return_std": float(np.std(returns)),
        "demo_seed": config.demo_seed, "demo_return": float(demo_return),
        "demo_length": int(len(states)), "seconds": time.perf_counter() - start,
    }
    return states, meta


@dataclasses.dataclass(frozen=True)
class ExpertSet:
    """The five demonstrations of one setting with their metadata."""

    setting: str
    """Key of SETTINGS."""
    states: tuple
    """Five arrays (T_p, obs_dim), in the order of Table 1."""
    meta: tuple
    """Five dicts as returned by `train_expert`."""

    def digest(self):
        """Short hash of the demonstrations: a result computed from other demos is stale."""
        h = hashlib.sha256()
        for s in self.states:
            h.update(np.ascontiguousarray(s).tobytes())
        return h.hexdigest()[:16]


def expert_file(setting, data_dir=DATA_DIR):
    """Path of the cached demonstrations of one setting."""
    return Path(data_dir) / f"experts_{setting}.npz"


def save_experts(expert_set, data_dir=DATA_DIR):
    """Write an ExpertSet as .npz (arrays `states_0..4` and a JSON string `meta`), atomically."""
    arrays = {f"states_{i}": s for i, s in enumerate(expert_set.states)}
    arrays["meta"] = np.array(json.dumps({"setting": expert_set.setting,
                                          "experts": list(expert_set.meta)}))
    _atomic_write(expert_file(expert_set.setting, data_dir), lambda f: np.savez(f, **arrays))


def load_experts(setting, data_dir=DATA_DIR):
    """Read and check the cached demonstrations of one setting.

    Raises FileNotFoundError when the file is absent, ValueError when its keys, shapes,
    dimension, values or parameters are not those of Table 1.
    """
    env_name, _ = SETTINGS[_check_choice(setting, "setting", SETTINGS)]
    path = expert_file(setting, data_dir)
    params = list(expert_params(setting))
    want = {"meta"} | {f"states_{i}" for i in range(len(params))}
    obs_dim = envs.make(env_name).obs_dim
    with np.load(path, allow_pickle=False) as f:
        if set(f.files) != want:
            raise ValueError(f"demonstration file {path}: expected keys {sorted(want)}, "
                             f"got {sorted(f.files)}")
        meta = json.loads(str(f["meta"]))
        states = tuple(np.array(f[f"states_{i}"]) for i in range(len(params)))
    for i, s in enumerate(states):
        if s.ndim != 2 or s.shape[1] != obs_dim or s.shape[0] < 1:
            raise ValueError(f"demonstration file {path}: states_{i} must have shape "
                             f"(T >= 1, {obs_dim}), got {s.shape}")
        if s.dtype != np.float64 or not np.all(np.isfinite(s)):
            raise ValueError(f"demonstration file {path}: states_{i} must be finite float64, "
                             f"got dtype {s.dtype}")
    got = [m.get("params") for m in meta.get("experts", [])]
    if meta.get("setting") != setting or got != params:
        raise ValueError(f"demonstration file {path}: metadata is for {meta.get('setting')!r} "
                         f"with parameters {got}, expected {setting!r} with {params}")
    return ExpertSet(setting, states, tuple(meta["experts"]))


def ensure_experts(settings=tuple(SETTINGS), regenerate=False, executor=None,
                   data_dir=DATA_DIR, config=None, progress=print):
    """Load the cached demonstrations of `settings`, training the missing ones.

    Parameters
    ----------
    regenerate : bool
        Retrain every expert of `settings` even when a cache file exists.
    executor : concurrent.futures.Executor, optional
        Where the trainings run (default: a process pool over the cores, see _pool).

    Returns
    -------
    dict setting -> ExpertSet
    """
    settings = _check_names(settings, "settings", SETTINGS)
    if not isinstance(regenerate, bool):
        raise TypeError(f"regenerate must be a bool, got {regenerate!r}")
    config = ExpertConfig() if config is None else config
    _check_progress(progress)
    out, todo = {}, []
    for setting in settings:
        if not regenerate and expert_file(setting, data_dir).exists():
            out[setting] = load_experts(setting, data_dir)
        else:
            todo.append(setting)
    if not todo:
        return out
    tasks = {(s, i): (train_expert, (SETTINGS[s][0], p, config))
             for s in todo for i, p in enumerate(expert_params(s))}

    def report(key, result, done):
        progress(f"[{done}/{len(tasks)}] expert {key[0]} {result[1]['params']}: eval return "
                 f"{result[1]['eval_return_mean']:.1f}, demo length {result[1]['demo_length']}, "
                 f"{result[1]['seconds']:.1f}s")

    results, failures = _run_tasks(tasks, executor, report, progress,
                                   lambda: f"no expert set was saved to {data_dir}")
    if failures:
        raise RuntimeError("expert trainings failed: " + "; ".join(map(str, failures)))
    for s in todo:
        n = len(expert_params(s))
        expert_set = ExpertSet(s, tuple(results[s, i][0] for i in range(n)),
                               tuple(results[s, i][1] for i in range(n)))
        save_experts(expert_set, data_dir)
        out[s] = expert_set
    return out


# ---------------------------------------------------------------------------------------
# Imitation (paper Sec. 3.3): DQN on pseudo-rewards computed at the end of each episode
# ---------------------------------------------------------------------------------------
def _run_rng(seed, method):
    """The Generator of one run's own randomness: directions, SCOTIL's subsample, and the
    random policy's actions.

    Spawned from (seed, method) and never shared with the learner, whose streams come from
    `seed` alone (dqn_numpy.train): seed s of SCOTIL, SMMOTIL and the controls shares the
    network initialisation and exploration (common random numbers).
    """
    return np.random.default_rng(np.random.SeedSequence([seed, RUN_KINDS.index(method)]))


def imitate(method, setting, seed, config=None, expert_set=None):
    """Train an agent on the agent's dynamics from imitation rewards alone.

    The environment reward is never given to the learner: it is recorded in
    ``history["return"]`` for evaluation only. No greedy checkpoint is selected
    (``keep_best`` and the periodic evaluation are off): Figure 3 plots the training
    curve, and the returned agent is the last one. The reward is
    smmotil.imitation_reward_fn with the config's reward fields.

    Returns
    -------
    history : dict of ndarray, as returned by dqn_numpy.train
    agent : dqn_numpy.DQNAgent
    """
    _check_choice(method, "method", METHODS)
    _check_choice(setting, "setting", SETTINGS)
    seed = _check_int(seed, "seed", 0)
    config = ExperimentConfig() if config is None else config
    expert_set = load_experts(setting) if expert_set is None else expert_set
    env_name, _ = SETTINGS[setting]
    env = _make_env(env_name, envs.PAPER_EXPERTS[env_name]["agent"], config.pendulum_version)
    reward_fn = smmotil.imitation_reward_fn(
        method, list(expert_set.states), _run_rng(seed, method),
        n_directions=config.n_directions, alpha=config.reward_alpha, beta=config.reward_beta,
        transform=config.reward_transform, smmotil_part=config.smmotil_part,
        scotil_atoms=config.scotil_atoms, scotil_exact_pool=config.scotil_exact_pool)
    dqn_config = config.dqn_config(seed, keep_best=False, eval_every=0)
    return dqn_numpy.train(env, dqn_config, config.episodes, reward_fn=reward_fn)


def control(kind, env_name, seed, config=None):
    """One control run on the agent's dynamics.

    - ``"true_reward"``: the same DQN trained on the environment's reward (upper reference;
      its training return, no checkpoint selection).
    - ``"constant"``: the same DQN given ``config.constant_reward`` on every step, a reward
      with no information about the experts. On CartPole it is a survival bonus that alone
      solves the task; on Pendulum it carries no signal at all.
    - ``"random"``: uniformly random actions (lower reference).
    - ``"true_reward_matched"``: the true reward scaled by ``config.constant_reward``, the
      mean scale of the imitation rewards. The DQN's learning depends on the reward's
      scale (on CartPole, +1 per step, this run is the constant control exactly), so this
      is the upper reference at the scale the imitating agents see; `summarize` normalises
      by the better of the two true-reward runs.

    Returns
    -------
    history : dict of ndarray with at least "return" and "length".
    """
    _check_choice(kind, "kind", CONTROLS)
    _check_choice(env_name, "env_name", envs.PAPER_EXPERTS)
    seed = _check_int(seed, "seed", 0)
    config = ExperimentConfig() if config is None else config
    env = _make_env(env_name, envs.PAPER_EXPERTS[env_name]["agent"], config.pendulum_version)
    if kind == "random":
        rng = _run_rng(seed, kind)
        episodes = [dqn_numpy.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                                      int(rng.integers(2**31))) for _ in range(config.episodes)]
        return {"return": np.array([total for _, total in episodes]),
                "length": np.array([len(states) for states, _ in episodes], dtype=np.int64)}
    reward_fn = None
    if kind == "constant":
        value = config.constant_reward

        def reward_fn(next_observations):
            return np.full(len(next_observations), value)
    dqn_config = config.dqn_config(seed, keep_best=False, eval_every=0)
    if kind == "true_reward_matched":
        scale = dqn_config.reward_scale * config.constant_reward
        dqn_config = dataclasses.replace(dqn_config, reward_scale=scale)
    history, _ = dqn_numpy.train(env, dqn_config, config.episodes, reward_fn=reward_fn)
    return history


def run_single(group, method, seed, config, expert_set=None):
    """One run of the sweep: a pure function of its arguments.

    `group` is a setting for the imitation methods and an environment name for the
    controls (they live on the agent's dynamics, which both settings of an environment
    share, so they run once per environment).
    """
    start = time.perf_counter()
    if method in METHODS:
        history, _ = imitate(method, group, seed, config, expert_set)
    else:
        history = control(method, group, seed, config)
    history = {k: np.asarray(v) for k, v in history.items()}
    history["seconds"] = np.array(time.perf_counter() - start)
    return history


# ---------------------------------------------------------------------------------------
# Saved runs: one file per run, named by everything it depends on, written atomically
# ---------------------------------------------------------------------------------------
RUN_INPUTS = {
    "scotil": ("n_directions", "reward_alpha", "reward_beta", "reward_transform",
               "scotil_atoms", "scotil_exact_pool"),
    "smmotil": ("n_directions", "reward_alpha", "reward_beta", "reward_transform",
                "smmotil_part"),
    "true_reward": (),
    "constant": ("constant_reward",),
    "random": (),
    "true_reward_matched": ("constant_reward",),
}
"""ExperimentConfig fields each run kind reads, besides episodes, pendulum_version and dqn.

A saved run is stale only when one of its own inputs changed: changing the constant reward
recomputes the constant control, not the imitation runs, and the summary's fields (windows,
bootstrap) recompute nothing."""


def _canonical(value):
    """Equal values, one form: numbers by value (1 == 1.0), containers element-wise."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    raise TypeError(f"cannot digest a config value of type {type(value).__name__}: {value!r}")


def config_digest(config, method=None):
    """Short hash of a config, or of only the fields that runs of `method` read.

    Configs equal in value give one digest: numbers are compared by value, ``dqn=None``
    means ``DQNConfig()``, and the learner's `seed` is left out (each run sets its own).
    """
    fields = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    dqn = config.dqn if config.dqn is not None else dqn_numpy.DQNConfig()
    fields["dqn"] = {k: v for k, v in dataclasses.asdict(dqn).items() if k != "seed"}
    if method is not None:
        keep = ("episodes", "pendulum_version", "dqn") + RUN_INPUTS[method]
        fields = {k: fields[k] for k in keep}
    text = json.dumps(_canonical(fields), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _atomic_write(path, write):
    """`write(file)` to a temporary file in the same folder, then rename: never half a file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _run_meta(group, method, seed, config, demo_digest):
    return {"group": group, "method": method, "seed": seed, "episodes": config.episodes,
            "config": config_digest(config, method), "demos": demo_digest}


def result_file(results_dir, meta):
    """Path of one run's result; the name carries a digest of all its inputs, so runs of
    different configs share a folder without overwriting each other."""
    key = hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()[:12]
    return Path(results_dir) / f"{meta['group']}__{meta['method']}__seed{meta['seed']:03d}__{key}.npz"


def _expected_arrays(meta):
    """name -> (dtype kind, shape) of every array that summarize reads from a run."""
    n = meta["episodes"]
    want = {"return": ("f", (n,)), "length": ("i", (n,)), "seconds": ("f", ())}
    if meta["method"] in METHODS:
        want["imitation_return"] = ("f", (n,))
    return want


def load_result(path, meta):
    """A saved run and why it is not usable: (history, None) or (None, reason).

    The file must have the metadata `meta` and every array that summarize reads, with its
    dtype kind and shape, finite; anything else is recomputed (the reason says why).
    """
    path = Path(path)
    if not path.exists():
        return None, "missing"
    try:
        with np.load(path, allow_pickle=False) as f:
            saved = json.loads(str(f["meta"]))
            history = {k: np.array(f[k]) for k in f.files if k != "meta"}
    except Exception as err:  # any damage: recompute, never trust
        return None, f"unreadable ({type(err).__name__}: {err})"
    if saved != meta:
        return None, "its metadata is for other inputs"
    for name, (kind, shape) in _expected_arrays(meta).items():
        if name not in history:
            return None, f"array {name!r} is missing"
        a = history[name]
        if a.dtype.kind != kind or a.shape != shape:
            return None, (f"array {name!r} has dtype {a.dtype} and shape {a.shape}, "
                          f"expected kind {kind!r} and shape {shape}")
        if not np.all(np.isfinite(a)):
            return None, f"array {name!r} is not finite"
    if np.any(history["length"] < 1):
        return None, "array 'length' has an episode shorter than one step"
    return history, None


# ---------------------------------------------------------------------------------------
# Running many tasks: any Executor; Ctrl-C, SIGTERM and a dead parent stop everything
# ---------------------------------------------------------------------------------------
class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped a sweep; finished runs are saved, the message says where."""

    def __init__(self, message, signum):
        super().__init__(message)
        self.signum = signum


def _watch_parent(parent_pid, first_ppid):
    """In a pool worker: exit as soon as the sweep's process is gone (however it died)."""
    while True:
        time.sleep(0.5)
        if os.getppid() != first_ppid:  # re-parented: the parent died
            os._exit(1)
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(1)


def _worker_init(parent_pid):
    """Pool worker set-up: Ctrl-C goes to the parent, which ends the workers with SIGTERM
    (the default action, whatever handler the worker inherited from its parent)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent_pid, os.getppid()), daemon=True).start()


def _pool(workers=None):
    """The default executor: a process pool whose workers die with the sweep's process,
    and which a sweep ends on Ctrl-C (an executor passed in by a user is left running)."""
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers or os.cpu_count(), initializer=_worker_init,
        initargs=(os.getpid(),))
    pool.ends_with_sweep = True
    return pool


def _end_pool(pool):
    """Cancel what has not started and end the workers now (not after their runs).

    ProcessPoolExecutor has no public call that ends running workers before Python 3.14
    (``terminate_workers``), so the worker processes are read from its ``_processes``.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(timeout=3)
        if p.is_alive():
            p.kill()


def _first_signal(signum, frame):
    """SIGINT/SIGTERM handler: raise KeyboardInterrupt once; a second signal exits at once."""
    def exit_now(*_):
        os._exit(128 + signum)

    signal.signal(signal.SIGINT, exit_now)
    signal.signal(signal.SIGTERM, exit_now)
    raise KeyboardInterrupt(signum)


@contextlib.contextmanager
def _signals_raise(restore_after_stop=True):
    """Turn SIGTERM into KeyboardInterrupt like SIGINT (main thread only; nests: the
    outermost context restores the previous handlers when it ends, and after a stop only
    if `restore_after_stop`: a process that is about to exit keeps "exit at once")."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is _first_signal):
        yield
        return
    old = {s: signal.signal(s, _first_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        if restore_after_stop or signal.getsignal(signal.SIGTERM) is _first_signal:
            for s, handler in old.items():
                signal.signal(s, handler)


def _call(fn, args):
    return fn(*args)


def _run_tasks(tasks, executor, on_result, progress, where):
    """Run `tasks` (key -> (fn, args)) on `executor` (default: _pool()) as they finish.

    `on_result(key, result, done)` is called in this process for each success (it saves);
    a crashing task is reported and does not stop the others. On Ctrl-C or SIGTERM the
    pending tasks are cancelled, the default pool's workers are ended, and SweepInterrupted
    is raised with `where()` in its message; a second signal exits at once.

    Returns (results dict, failures list).
    """
    results, failures = {}, []
    if not tasks:
        return results, failures
    own = executor is None
    ex = _pool() if own else executor
    futures = {}
    try:
        with _signals_raise():
            try:
                for key, (fn, args) in tasks.items():
                    futures[ex.submit(_call, fn, args)] = key
                for done, fut in enumerate(concurrent.futures.as_completed(futures), 1):
                    key = futures[fut]
                    try:
                        result = fut.result()
                    except Exception as err:  # one crash must not lose the others
                        failures.append((*key, repr(err)))
                        progress(f"[{done}/{len(tasks)}] FAILED {key}: {err!r}")
                        continue
                    results[key] = result
                    on_result(key, result, done)
            except KeyboardInterrupt as err:
                signum = err.args[0] if err.args and isinstance(err.args[0], int) else signal.SIGINT
                for fut in futures:
                    fut.cancel()
                if getattr(ex, "ends_with_sweep", False):
                    _end_pool(ex)
                raise SweepInterrupted(f"interrupted: {where()}; run the same command again "
                                       f"to resume", int(signum)) from None
    finally:
        if own:
            ex.shutdown(wait=True)
    return results, failures


@contextlib.contextmanager
def _sweep_lock(results_dir, progress):
    """One sweep per results folder at a time (an flock, released when the process dies)."""
    import fcntl

    path = Path(results_dir) / ".sweep.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            raise RuntimeError(f"another sweep (process {holder}) is running in {results_dir}; "
                               f"wait for it to finish or use another results dir") from None
        left = os.pread(fd, 64, 0).decode(errors="replace").strip()
        if left:
            progress(f"taking over the lock of {results_dir} left by process {left}, "
                     f"which has ended")
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        for tmp in Path(results_dir).glob("*.tmp"):  # half-written by a killed sweep
            tmp.unlink()
        try:
            yield
        finally:
            os.ftruncate(fd, 0)  # only a killed process leaves its pid behind
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------------------
# The sweep of Figure 3
# ---------------------------------------------------------------------------------------
def _check_progress(progress):
    if not callable(progress):
        raise TypeError(f"progress must be a callable taking one str (e.g. print), "
                        f"got {progress!r}")


def _check_expert_sets(expert_sets, settings):
    if not isinstance(expert_sets, dict):
        raise TypeError(f"expert_sets must be a dict setting -> ExpertSet, got "
                        f"{type(expert_sets).__name__}")
    for s in settings:
        if s not in expert_sets:
            raise ValueError(f"expert_sets has no demonstrations for {s!r}; it has "
                             f"{sorted(expert_sets)}")
        if not isinstance(expert_sets[s], ExpertSet):
            raise TypeError(f"expert_sets[{s!r}] must be an ExpertSet, got "
                            f"{type(expert_sets[s]).__name__}")


def _writable(folder, name):
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.NamedTemporaryFile(dir=folder).close()
    except OSError as err:
        raise ValueError(f"{name} {folder} cannot be written: {err}") from None


def _sweep_args(seeds, config, episodes, executor, progress, results_dir, figures_dir):
    """The checked (seeds, config, results_dir, figures_dir) of a sweep's arguments."""
    seeds = _check_seeds(seeds)
    if config is not None and not isinstance(config, ExperimentConfig):
        raise TypeError(f"config must be an ExperimentConfig or None, got "
                        f"{type(config).__name__}")
    config = ExperimentConfig() if config is None else config
    if episodes is not None:
        config = dataclasses.replace(config, episodes=_check_int(episodes, "episodes", 1))
    if executor is not None and not isinstance(executor, concurrent.futures.Executor):
        raise TypeError(f"executor must be a concurrent.futures.Executor or None, got "
                        f"{type(executor).__name__}")
    _check_progress(progress)
    results_dir = Path(results_dir)
    figures_dir = results_dir if figures_dir is None else Path(figures_dir)
    _writable(results_dir, "results_dir")
    _writable(figures_dir, "figures_dir")
    return seeds, config, results_dir, figures_dir


def run_experiment(settings=tuple(SETTINGS), methods=RUN_KINDS, seeds=10, episodes=None,
                   executor=None, results_dir=RESULTS_DIR, figures_dir=None, config=None,
                   expert_sets=None, progress=print):
    """Run the reproduction of Figure 3 and summarise it.

    Every run is an independent pure function of (group, method, seed, config) submitted
    to `executor`; each finished run is saved atomically to `results_dir` as soon as it
    arrives, under a name that carries a digest of its inputs. So an interrupted sweep
    resumes where it stopped, and a saved run is reused only when it was computed from the
    same inputs and holds every array the summary reads (else it is recomputed, and the
    progress line says why). One sweep at a time may use a results dir.

    Parameters
    ----------
    settings, methods : list of str
        Keys of SETTINGS; "scotil", "smmotil", "true_reward", "constant", "random".
    seeds : int or list of distinct int
        An int n means seeds 0..n−1.
    episodes : int, optional
        Overrides ``config.episodes``.
    executor : concurrent.futures.Executor, optional
        Any Executor (a Dask ``client.get_executor()``, loky, ...); it is not shut down.
        Default: a process pool over the cores whose workers end with this process.
    results_dir, figures_dir : path-like
        Where runs and ``summary.json`` go; where the PNGs and a copy of the summary go
        (default: results_dir).
    config : ExperimentConfig, optional
    expert_sets : dict setting -> ExpertSet, optional
        Default: the cached demonstrations.
    progress : callable(str)
        Receives one line per finished run, with elapsed time and ETA.

    Returns
    -------
    summary : dict (also written to ``results_dir/summary.json``)

    Raises
    ------
    SweepInterrupted
        On Ctrl-C or SIGTERM, after the workers have ended; finished runs stay saved.
    RuntimeError
        When another sweep holds `results_dir`; or after every other run has finished
        and been saved, when some runs crashed (the message names each).
    """
    settings = _check_names(settings, "settings", SETTINGS)
    methods = _check_names(methods, "methods", RUN_KINDS)
    seeds, config, results_dir, figures_dir = _sweep_args(
        seeds, config, episodes, executor, progress, results_dir, figures_dir)
    imitation = any(m in METHODS for m in methods)
    with _sweep_lock(results_dir, progress):
        if expert_sets is None and imitation:
            expert_sets = ensure_experts(settings, executor=executor, progress=progress)
        if imitation:
            _check_expert_sets(expert_sets, settings)
        return _sweep(settings, methods, seeds, config, executor, results_dir, figures_dir,
                      expert_sets, progress)


def _collect(runs, results_dir, executor, progress):
    """Load or compute `runs` (key -> (group, method, seed, config, expert_set or None)).

    A run saved in `results_dir` from the same inputs is loaded; every other run is
    computed on `executor` and saved atomically as soon as it arrives. Returns (results
    dict key -> history, failures list, number of runs computed).
    """
    metas = {key: _run_meta(g, m, s, config, expert_set.digest() if m in METHODS else "")
             for key, (g, m, s, config, expert_set) in runs.items()}
    results, tasks, same = {}, {}, {}  # same: key -> the key of an identical run
    first = {}
    for key, meta in metas.items():
        path = result_file(results_dir, meta)
        if path in first:  # two keys, one run (e.g. a variant that this method ignores)
            same[key] = first[path]
            continue
        first[path] = key
        saved, reason = load_result(path, meta)
        if saved is not None:
            results[key] = saved
            continue
        if reason != "missing":
            progress(f"recomputing {path.name}: {reason}")
        tasks[key] = (run_single, runs[key])
    progress(f"{len(first)} runs: {len(first) - len(tasks)} already saved, {len(tasks)} to "
             f"compute, in {results_dir}")
    start = time.perf_counter()

    def save(key, history, done):
        meta = np.array(json.dumps(metas[key]))
        _atomic_write(result_file(results_dir, metas[key]),
                      lambda f: np.savez(f, **history, meta=meta))
        elapsed = time.perf_counter() - start
        final = float(np.mean(history["return"][-runs[key][3].final_window:]))
        progress(f"[{done}/{len(tasks)}] {' '.join(map(str, key))}: final return {final:.1f} "
                 f"({float(history['seconds']):.1f}s) elapsed {elapsed:.0f}s "
                 f"eta {elapsed / done * (len(tasks) - done):.0f}s")

    def where():
        saved = sum(path.exists() for path in first)
        return f"{saved} of {len(first)} runs are saved in {results_dir}"

    fresh, failures = _run_tasks(tasks, executor, save, progress, where)
    results.update(fresh)
    results.update({key: results[other] for key, other in same.items() if other in results})
    return results, failures, len(fresh)


def _write_json(data, folders, name):
    text = json.dumps(data, indent=1).encode()
    for folder in set(folders):
        _atomic_write(Path(folder) / name, lambda f: f.write(text))


def _sweep(settings, methods, seeds, config, executor, results_dir, figures_dir, expert_sets,
           progress):
    """The body of run_experiment once its arguments are checked and the folder locked."""
    runs = {}  # (group, method, seed) -> run_single's arguments; controls once per env
    for m in methods:
        groups = settings if m in METHODS else sorted({SETTINGS[s][0] for s in settings})
        runs.update({(g, m, s): (g, m, s, config, expert_sets[g] if m in METHODS else None)
                     for g in groups for s in seeds})
    start = time.perf_counter()
    results, failures, computed = _collect(runs, results_dir, executor, progress)
    summary = summarize(results, settings, methods, seeds, config)
    summary["failures"] = [list(f) for f in failures]
    summary["computed_runs"] = computed                # runs computed by this call, and
    summary["seconds"] = time.perf_counter() - start  # its wall time (resumed runs excluded)
    _write_json(summary, (results_dir, figures_dir), "summary.json")
    plot_figure3(summary, figures_dir)
    if failures:
        raise RuntimeError("runs failed (group, method, seed, error): "
                           + "; ".join(map(str, failures)))
    return summary


# ---------------------------------------------------------------------------------------
# Statistics: curves, final scores, normalised scores, SMMOTIL − SCOTIL interval, verdict
# ---------------------------------------------------------------------------------------
def moving_average(x, window):
    """Trailing mean over `window` episodes (over the episodes so far for the first ones).

    >>> moving_average([1.0, 3.0, 5.0, 7.0], 2).tolist()
    [1.0, 2.0, 4.0, 6.0]
    """
    window = _check_int(window, "window", 1)
    x = np.asarray(x, dtype=np.float64)
    c = np.concatenate(([0.0], np.cumsum(x)))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def bootstrap_difference(a, b, samples, confidence, rng):
    """Percentile bootstrap interval of mean(a) − mean(b), each group resampled on its own.

    Also returns Welch's t statistic and its Welch–Satterthwaite degrees of freedom (no
    p-value: that needs the Student-t CDF, which numpy does not provide).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    ia = rng.integers(len(a), size=(samples, len(a)))
    ib = rng.integers(len(b), size=(samples, len(b)))
    diffs = a[ia].mean(axis=1) - b[ib].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(diffs, [tail, 1.0 - tail])
    va, vb = ((a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)) if min(len(a), len(b)) > 1
              else (np.nan, np.nan))
    t = (a.mean() - b.mean()) / np.sqrt(va + vb) if va + vb > 0 else np.nan
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if va + vb > 0 else np.nan
    return {"difference": float(a.mean() - b.mean()), "ci_low": float(lo), "ci_high": float(hi),
            "welch_t": float(t), "welch_df": float(df)}


def spread_ratio(a, b, samples, confidence, rng):
    """Ratio of the across-seed standard deviations std(a) / std(b) (ddof = 1), with a
    percentile bootstrap interval (each group resampled on its own).

    The paper's "SCOTIL presents a higher variance" is a claim about this ratio with a =
    SCOTIL's and b = SMMOTIL's per-seed scores: above 1 where the claim holds. A resample
    whose b has no spread gives an infinite ratio, which the interval keeps (it picks
    order statistics, no interpolation).

    >>> out = spread_ratio([0.0, 2.0, 4.0], [0.0, 1.0, 2.0], 200, 0.9, np.random.default_rng(0))
    >>> out["ratio"]
    2.0
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if min(len(a), len(b)) < 2:
        raise ValueError(f"spread_ratio needs >= 2 values per group, got {len(a)} and {len(b)}")
    ia = rng.integers(len(a), size=(samples, len(a)))
    ib = rng.integers(len(b), size=(samples, len(b)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = a[ia].std(axis=1, ddof=1) / b[ib].std(axis=1, ddof=1)
        ratio = a.std(ddof=1) / b.std(ddof=1)
    ratios = np.where(np.isnan(ratios), 1.0, ratios)  # 0/0: both without spread, equal
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(ratios, [tail, 1.0 - tail], method="inverted_cdf")
    return {"ratio": float(ratio), "ci_low": float(lo), "ci_high": float(hi)}


def instability(returns):
    """Within-run instability: the mean |R_{e+1} − R_e| of the true episode return over the
    second half of a run.

    The second half, because the first is the learning phase, where large changes are
    progress, not instability; absolute episode-to-episode changes, because they measure
    how much a policy that has (mostly) converged still jumps, independently of its level.

    >>> float(instability([0.0, 0.0, 1.0, 3.0, 2.0]))
    1.5
    """
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 1 or len(returns) < 4:
        raise ValueError(f"returns must be 1D with >= 4 episodes, got shape {returns.shape}")
    return np.mean(np.abs(np.diff(returns[len(returns) // 2:])))


def _variance_verdict(low, high, neutral):
    if low > neutral:
        return "SCOTIL more variable (paper's claim holds)"
    if high < neutral:
        return "SMMOTIL more variable (paper's claim reversed)"
    return "no significant difference (claim not supported)"


SCORES = {
    "final": "mean true return of the last `final_window` episodes (where the run ends up)",
    "whole_run": "mean true return over all episodes (the paper's 'constantly higher "
                 "through the episodes': learning speed counts)",
}
"""The two per-seed scores of a run that the summary compares."""


def _claim_verdict(test):
    if test["ci_low"] > 0:
        return "SMMOTIL above SCOTIL (paper's claim holds)"
    if test["ci_high"] < 0:
        return "SCOTIL above SMMOTIL (paper's claim reversed)"
    return "no significant difference (claim not supported)"


def summarize(results, settings, methods, seeds, config):
    """Per setting and run kind: moving-average curves (mean, std over seeds), the two
    scores of SCORES (mean, population std over seeds, per seed), the normalised final
    score (random = 0, true-reward DQN = 1), and for each score the bootstrap interval of
    SMMOTIL − SCOTIL with the verdict on the paper's claim."""
    rng = np.random.default_rng(np.random.SeedSequence([len(seeds), config.bootstrap_samples]))
    out = {"config": _canonical(dataclasses.asdict(config)), "seeds": list(seeds),
           "scores": SCORES, "settings": {}}
    for setting in settings:
        env_name = SETTINGS[setting][0]
        entry = {"env": env_name, "methods": {}}
        per_seed = {}
        for m in methods:
            g = setting if m in METHODS else env_name
            runs = [results[g, m, s] for s in seeds if (g, m, s) in results]
            if not runs:
                continue
            curves = np.array([moving_average(r["return"], config.moving_window) for r in runs])
            per_seed[m] = {"final": np.array([np.mean(r["return"][-config.final_window:])
                                              for r in runs]),
                           "whole_run": np.array([np.mean(r["return"]) for r in runs])}
            stats = {"n_seeds": len(runs), "curve_mean": curves.mean(axis=0).tolist(),
                     "curve_std": curves.std(axis=0).tolist()}
            for kind, x in per_seed[m].items():
                stats.update({f"{kind}_mean": float(x.mean()), f"{kind}_std": float(x.std()),
                              f"{kind}_per_seed": x.tolist()})
            stats["mean_imitation_reward_per_step"] = (
                float(np.sum([np.sum(r["imitation_return"]) for r in runs])
                      / np.sum([np.sum(r["length"]) for r in runs])) if m in METHODS else None)
            entry["methods"][m] = stats
        uppers = [k for k in ("true_reward", "true_reward_matched") if k in per_seed]
        if "random" in per_seed and uppers:
            best = max(uppers, key=lambda k: per_seed[k]["final"].mean())
            lo, hi = per_seed["random"]["final"].mean(), per_seed[best]["final"].mean()
            entry["normaliser"] = best
            for m, x in per_seed.items():
                entry["methods"][m]["normalised_score"] = float((x["final"].mean() - lo) / (hi - lo))
        if "scotil" in per_seed and "smmotil" in per_seed:
            for kind in SCORES:
                test = bootstrap_difference(per_seed["smmotil"][kind], per_seed["scotil"][kind],
                                            config.bootstrap_samples, config.confidence, rng)
                test["verdict"] = _claim_verdict(test)
                entry["smmotil_minus_scotil" + ("" if kind == "final" else f"_{kind}")] = test
            if len(seeds) >= 2 and config.episodes >= 4:  # what its two statistics need
                entry["variance_claim"] = _variance_claim(results, setting, seeds, config, rng,
                                                          per_seed)
        out["settings"][setting] = entry
    return out


def _variance_claim(results, setting, seeds, config, rng, per_seed):
    """The paper's "SCOTIL's method presents a higher variance in rewards, and is unstable":
    across seeds (spread_ratio of the final scores) and within runs (instability)."""
    spread = spread_ratio(per_seed["scotil"]["final"], per_seed["smmotil"]["final"],
                          config.bootstrap_samples, config.confidence, rng)
    spread["verdict"] = _variance_verdict(spread["ci_low"], spread["ci_high"], 1.0)
    within = {m: np.array([instability(results[setting, m, s]["return"]) for s in seeds
                           if (setting, m, s) in results]) for m in METHODS}
    jumps = bootstrap_difference(within["scotil"], within["smmotil"],
                                 config.bootstrap_samples, config.confidence, rng)
    jumps.update(scotil_mean=float(within["scotil"].mean()),
                 smmotil_mean=float(within["smmotil"].mean()),
                 verdict=_variance_verdict(jumps["ci_low"], jumps["ci_high"], 0.0))
    return {"spread_ratio_scotil_over_smmotil": spread,
            "instability_scotil_minus_smmotil": jumps}


# ---------------------------------------------------------------------------------------
# Figure 3
# ---------------------------------------------------------------------------------------
STYLE = {"smmotil": ("SMMOTIL", "C0", "-"), "scotil": ("SCOTIL", "C1", "-"),
         "true_reward_matched": ("DQN on true reward, matched scale", "k", "-"),
         "true_reward": ("DQN on true reward, scale 1 (extra)", "0.45", "--"),
         "constant": ("constant reward", "C2", "-"), "random": ("random policy", "C7", "-")}
"""Label, colour and line style of each run kind in Figure 3."""


def _save_figure(fig, path):
    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=90))


def plot_figure3(summary, figures_dir=None):
    """The four panels of Figure 3: mean ± std over seeds of the moving true return.

    Writes ``figure3_<setting>.png`` per setting and ``figure3.png`` (all panels) to
    `figures_dir` when given, atomically; returns the matplotlib Figure of all panels.
    """
    from matplotlib.figure import Figure

    def draw(ax, setting, entry):
        for m, stats in entry["methods"].items():
            label, colour, style = STYLE[m]
            mean, std = np.array(stats["curve_mean"]), np.array(stats["curve_std"])
            x = np.arange(1, len(mean) + 1)
            ax.plot(x, mean, style, color=colour, label=label, lw=1.5)
            ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2, lw=0)
        ax.set_title(setting)
        ax.set_xlabel("episode")
        ax.set_ylabel(f"true return, moving mean ({summary['config']['moving_window']:.0f} ep.)")

    items = list(summary["settings"].items())
    cols = min(2, len(items))
    rows = -(-len(items) // cols)
    fig = Figure(figsize=(6 * cols, 4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, (setting, entry) in zip(axes, items):
        draw(ax, setting, entry)
        if figures_dir is not None:
            single = Figure(figsize=(6, 4), layout="constrained")
            ax1 = single.subplots()
            draw(ax1, setting, entry)
            ax1.legend(fontsize=8)
            _save_figure(single, Path(figures_dir) / f"figure3_{setting}.png")
    for ax in axes[len(items):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8)
    if figures_dir is not None:
        _save_figure(fig, Path(figures_dir) / "figure3.png")
    return fig


def format_experts(expert_sets):
    """The table of the experts (Table 1 with what was measured) as plain text."""
    lines = [f"{'setting':16s} {'parameters':34s} {'eval return':>11s} {'demo return':>11s} "
             f"{'demo length':>11s} {'train s':>8s}"]
    for setting, expert_set in expert_sets.items():
        for m in expert_set.meta:
            lines.append(f"{setting:16s} {str(m['params']):34s} {m['eval_return_mean']:11.1f} "
                         f"{m['demo_return']:11.1f} {m['demo_length']:11d} {m['seconds']:8.1f}")
    return "\n".join(lines)


def format_verdict(summary):
    """The verdict table (paper claims vs this run) as plain text."""
    lines = [f"{'setting':17s} {'run':19s} {'final mean':>10s} {'std':>7s} {'norm.':>6s} "
             f"{'whole-run mean':>14s} {'std':>7s}"]
    for setting, entry in summary["settings"].items():
        for m, s in entry["methods"].items():
            norm = s.get("normalised_score")
            lines.append(f"{setting:17s} {m:19s} {s['final_mean']:10.1f} {s['final_std']:7.1f} "
                         f"{'' if norm is None else f'{norm:6.2f}':>6s} "
                         f"{s['whole_run_mean']:14.1f} {s['whole_run_std']:7.1f}")
        for key, label in (("smmotil_minus_scotil", "final"),
                           ("smmotil_minus_scotil_whole_run", "whole run")):
            t = entry.get(key)
            if t:
                lines.append(f"{setting:17s} SMMOTIL−SCOTIL, {label}: {t['difference']:+.1f} "
                             f"[{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] -> {t['verdict']}")
        v = entry.get("variance_claim")
        if v:
            r, d = v["spread_ratio_scotil_over_smmotil"], v["instability_scotil_minus_smmotil"]
            lines.append(f"{setting:17s} seed spread SCOTIL/SMMOTIL: {r['ratio']:.2f} "
                         f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}] -> {r['verdict']}")
            lines.append(f"{setting:17s} instability SCOTIL−SMMOTIL: {d['difference']:+.1f} "
                         f"[{d['ci_low']:+.1f}, {d['ci_high']:+.1f}] -> {d['verdict']}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Sensitivity: each choice the paper leaves open, changed alone
# ---------------------------------------------------------------------------------------
SENSITIVITY = {
    "default": ({}, "every default: β = 1, α·exp(−β·n·c), agent part, Pendulum-v0, "
                    "subsample, K = 50; true return"),
    "beta=0.2": ({"reward_beta": 0.2}, "reward sharpness β = 0.2"),
    "beta=5": ({"reward_beta": 5.0}, "reward sharpness β = 5"),
    "negative cost": ({"reward_transform": "negative"}, "reward −n·c, the literal negative cost"),
    "full tuple": ({"smmotil_part": "tuple"}, "SMMOTIL rewarded by the full-tuple cost"),
    "Pendulum-v1": ({"pendulum_version": "v1"}, "the agent on Pendulum-v1 (experts stay v0)"),
    "exact pool": ({"scotil_exact_pool": True}, "SCOTIL matches the whole pool, no subsample"),
    "K=5": ({"n_directions": 5}, "K = 5 directions instead of 50"),
    "imitation reward": ({}, "the default runs compared on the imitation reward each agent "
                             "is trained on (the paper's 'mean rewards' read literally)"),
}
"""The sensitivity study: name -> (ExperimentConfig changes, what it means). Pendulum-v1
applies to the Pendulum panels only; "imitation reward" reuses the default runs."""
SENSITIVITY_SEEDS = 6
"""Seeds per cell of the sensitivity study."""


def _choice_applies(choice, setting):
    return choice != "Pendulum-v1" or SETTINGS[setting][0] == "Pendulum"


def run_sensitivity(settings=tuple(SETTINGS), choices=tuple(SENSITIVITY),
                    seeds=SENSITIVITY_SEEDS, episodes=None, executor=None,
                    results_dir=RESULTS_DIR / "full", figures_dir=None, config=None,
                    expert_sets=None, progress=print):
    """SMMOTIL − SCOTIL with each open choice of SENSITIVITY changed alone from `config`.

    All runs go through one pool, saved and resumed like run_experiment's; by default they
    share results/full, so the default cells reuse the full reproduction's runs (the file
    names carry every input, so nothing is overwritten). Per (panel, choice) cell: the
    bootstrap interval of SMMOTIL − SCOTIL of the final score and the verdict. Writes
    ``sensitivity.json`` to results_dir and figures_dir and ``sensitivity.png`` (forest
    plot) to figures_dir (default: results_dir).

    Returns
    -------
    study : dict with "cells" {setting: {choice: test}}, "choices", "seeds", "seconds".
    """
    settings = _check_names(settings, "settings", SETTINGS)
    choices = _check_names(choices, "choices", SENSITIVITY)
    seeds, base, results_dir, figures_dir = _sweep_args(
        seeds, config, episodes, executor, progress, results_dir, figures_dir)
    configs = {c: dataclasses.replace(base, **SENSITIVITY[c][0]) for c in choices}
    with _sweep_lock(results_dir, progress):
        if expert_sets is None:
            expert_sets = ensure_experts(settings, executor=executor, progress=progress)
        _check_expert_sets(expert_sets, settings)
        runs = {(c, g, m, s): (g, m, s, configs[c], expert_sets[g])
                for c in choices for g in settings if _choice_applies(c, g)
                for m in METHODS for s in seeds}
        start = time.perf_counter()
        results, failures, computed = _collect(runs, results_dir, executor, progress)
        if failures:
            raise RuntimeError("runs failed: " + "; ".join(map(str, failures)))
        rng = np.random.default_rng(np.random.SeedSequence([len(seeds), base.bootstrap_samples]))
        curve = {c: ("imitation_return" if c == "imitation reward" else "return") for c in choices}
        cells = {}
        for g in settings:
            cells[g] = {}
            for c in choices:
                if not _choice_applies(c, g):
                    continue
                score = {m: np.array([np.mean(results[c, g, m, s][curve[c]][-base.final_window:])
                                      for s in seeds]) for m in METHODS}
                test = bootstrap_difference(score["smmotil"], score["scotil"],
                                            base.bootstrap_samples, base.confidence, rng)
                test["verdict"] = _claim_verdict(test)
                test.update(scotil_mean=float(score["scotil"].mean()),
                            smmotil_mean=float(score["smmotil"].mean()))
                cells[g][c] = test
        study = {"choices": {c: SENSITIVITY[c][1] for c in choices}, "seeds": seeds,
                 "config": _canonical(dataclasses.asdict(base)), "cells": cells,
                 "computed_runs": computed, "seconds": time.perf_counter() - start}
        _write_json(study, (results_dir, figures_dir), "sensitivity.json")
        _save_figure(plot_sensitivity(study), figures_dir / "sensitivity.png")
    return study


def plot_sensitivity(study):
    """Forest plot: per panel, SMMOTIL − SCOTIL of the final score with its interval, one
    row per choice; filled where the interval excludes 0."""
    from matplotlib.figure import Figure

    choices = list(study["choices"])
    fig = Figure(figsize=(3.2 * len(study["cells"]), 0.35 * len(choices) + 1.4),
                 layout="constrained")
    axes = fig.subplots(1, len(study["cells"]), sharey=True, squeeze=False)[0]
    for ax, (setting, cells) in zip(axes, study["cells"].items()):
        for row, c in enumerate(choices):
            if c not in cells:
                continue
            t = cells[c]
            significant = t["ci_low"] > 0 or t["ci_high"] < 0
            ax.errorbar(t["difference"], row, xerr=[[t["difference"] - t["ci_low"]],
                                                    [t["ci_high"] - t["difference"]]],
                        fmt="o", color="C3" if significant else "C0",
                        mfc="C3" if significant else "white", capsize=2)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(setting, fontsize=9)
        ax.set_xlabel("SMMOTIL − SCOTIL, final score")
    axes[0].set_yticks(range(len(choices)), choices, fontsize=8)
    axes[0].invert_yaxis()
    return fig


def format_sensitivity(study):
    """The sensitivity table as Markdown: panel × choice -> difference [interval], verdict."""
    lines = ["| panel | choice | SMMOTIL − SCOTIL | 95 % interval | verdict |",
             "|---|---|---:|---:|---|"]
    for setting, cells in study["cells"].items():
        for c, t in cells.items():
            lines.append(f"| {setting} | {c} | {t['difference']:+.1f} | "
                         f"[{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] | {t['verdict']} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Animations: experts and trained agents, from recorded states
# ---------------------------------------------------------------------------------------
def _draw_state(env_name, length, obs):
    """Line segments of one frame: Pendulum's rod from the pivot, or CartPole's cart and
    pole (length is the pole's half-length, so the pole is 2·length long)."""
    if env_name == "Pendulum":
        angle = math.atan2(obs[1], obs[0])  # θ = 0 upright, from (cos θ, sin θ)
        return [[0.0, length * math.sin(angle)], [0.0, length * math.cos(angle)]], None
    x, angle = obs[0], obs[2]
    return [[x, x + 2 * length * math.sin(angle)], [0.0, 2 * length * math.cos(angle)]], x


def animate(trajectories, env_name, lengths, titles, path, fps=20, stride=2):
    """Write a GIF of recorded observations side by side (matplotlib's animation module,
    Pillow writer). A trajectory that ends early holds its last state, marked "ended".

    Parameters
    ----------
    trajectories : list of ndarray (T_i, obs_dim)
    env_name : "Pendulum" or "CartPole"
    lengths : list of float, each pole's `length` parameter
    titles : list of str
    path : path-like, the .gif to write (atomically)
    fps, stride : frames per second; every `stride`-th state is a frame

    Returns
    -------
    n_frames : int
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.figure import Figure

    _check_choice(env_name, "env_name", ("Pendulum", "CartPole"))
    if not (len(trajectories) == len(lengths) == len(titles) >= 1):
        raise ValueError(f"trajectories, lengths and titles must have one entry per panel, "
                         f"got {len(trajectories)}, {len(lengths)}, {len(titles)}")
    n_frames = max(-(-len(t) // _check_int(stride, "stride", 1)) for t in trajectories)
    fig = Figure(figsize=(1.9 * len(trajectories), 2.1), dpi=60, layout="constrained")
    axes = fig.subplots(1, len(trajectories), squeeze=False)[0]
    reach = 2 * max(lengths) if env_name == "CartPole" else max(lengths)
    artists = []
    for ax, title, length in zip(axes, titles, lengths):
        if env_name == "Pendulum":
            ax.set_xlim(-1.15 * reach, 1.15 * reach)
            ax.set_ylim(-1.15 * reach, 1.15 * reach)
        else:
            ax.set_xlim(-2.6, 2.6)
            ax.set_ylim(-0.3, 1.1 * reach + 0.2)
            ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(title, fontsize=7)
        pole, = ax.plot([], [], "-", color="C0", lw=3, solid_capstyle="round")
        on_cart = env_name == "CartPole"  # a cart, or the pendulum's pivot
        cart, = ax.plot([], [], "s" if on_cart else "o", color="k" if on_cart else "0.3",
                        ms=9 if on_cart else 4)
        text = ax.text(0.03, 0.03, "", transform=ax.transAxes, fontsize=6)
        artists.append((pole, cart, text))

    def frame(i):
        for traj, length, (pole, cart, text) in zip(trajectories, lengths, artists):
            t = min(i * stride, len(traj) - 1)
            (xs, ys), x = _draw_state(env_name, length, traj[t])
            pole.set_data(xs, ys)
            cart.set_data([x] if x is not None else [0.0], [0.0])
            text.set_text(f"step {t + 1}" + (" (ended)" if i * stride >= len(traj) else ""))
        return [a for group in artists for a in group]

    anim = FuncAnimation(fig, frame, frames=n_frames, blit=False)
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.gif")  # the writer needs a real file name
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return n_frames


ANIMATED = ("pendulum-length", "cartpole-length")
"""The panels whose experts and trained agents are animated."""


def make_animations(figures_dir=FIGURES_DIR, settings=ANIMATED, seed=0, config=None,
                    progress=print):
    """GIFs of the five experts of each panel and of a trained SCOTIL and SMMOTIL agent.

    The agents are trained with `imitate` (seed `seed`, the full config) and then run
    greedily from the same start state on the agent's dynamics. Writes
    ``experts_<setting>.gif`` and ``agents_<setting>.gif``; returns {path: n_frames}.
    """
    config = ExperimentConfig() if config is None else config
    written = {}
    for setting in _check_names(list(settings), "settings", SETTINGS):
        env_name, key = SETTINGS[setting]
        expert_set = load_experts(setting)
        lengths = [m["params"]["length"] for m in expert_set.meta]
        path = Path(figures_dir) / f"experts_{setting}.gif"
        written[path] = animate(list(expert_set.states), env_name, lengths,
                                [f"{key} = {m['params'][key]}" for m in expert_set.meta], path)
        agent_params = envs.PAPER_EXPERTS[env_name]["agent"]
        env = _make_env(env_name, agent_params, config.pendulum_version)
        trajectories = []
        for method in METHODS:
            _, agent = imitate(method, setting, seed, config, expert_set)
            states, ret = dqn_numpy.rollout(env, agent.greedy_action, seed=config.episodes)
            trajectories.append(states)
            progress(f"{setting} {method}: trained, greedy return {ret:.1f}")
        path = Path(figures_dir) / f"agents_{setting}.gif"
        written[path] = animate(trajectories, env_name, [agent_params["length"]] * 2,
                                [f"SCOTIL agent ({setting})", f"SMMOTIL agent ({setting})"], path)
        progress(f"wrote {path} and the experts' GIF")
    return written


# ---------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------
QUICK = {"seeds": 3, "episodes": 100}
"""`--quick`: the reduced sweep for a first look and for CI."""
FULL = {"seeds": 10, "episodes": ExperimentConfig.episodes}
"""The full default reproduction: the only sweep that writes the committed figures/."""


def main(argv=None):
    """`python reproduce.py [--quick] ...`: reproduce Figure 3 (see --help). Returns the exit
    status: 0 done, 1 some runs failed or the results dir is busy, 130/143 interrupted."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="reproduce.py", allow_abbrev=False,
        description="Reproduce Figure 3 of Sebag, Cohen & Deisenroth, arXiv:2307.10810: "
        "SCOTIL vs SMMOTIL imitation of the Table 1 experts, with controls. Ctrl-C stops "
        "it; running the same command again resumes.")
    job = parser.add_mutually_exclusive_group()
    job.add_argument("--quick", action="store_true",
                     help=f"reduced sweep ({QUICK['seeds']} seeds, {QUICK['episodes']} "
                     "episodes) into results/quick")
    job.add_argument("--sensitivity", action="store_true",
                     help=f"the sensitivity study ({SENSITIVITY_SEEDS} seeds per cell; "
                     "see --choices) instead of Figure 3")
    job.add_argument("--animations", action="store_true",
                     help="GIFs of the experts and of a trained SCOTIL and SMMOTIL agent")
    parser.add_argument("--seeds", type=int, default=None,
                        help=f"number of seeds (default {FULL['seeds']}, "
                        f"{SENSITIVITY_SEEDS} with --sensitivity)")
    parser.add_argument("--episodes", type=int, default=None,
                        help=f"episodes per run (default {FULL['episodes']})")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS),
                        help="panels to run (default: all four)")
    parser.add_argument("--methods", nargs="+", default=list(RUN_KINDS), choices=list(RUN_KINDS),
                        help="methods and controls to run (default: all)")
    parser.add_argument("--choices", nargs="+", default=list(SENSITIVITY),
                        choices=list(SENSITIVITY),
                        help="with --sensitivity: the choices to vary (default: all)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(),
                        help="processes of the pool (default: the machine's cores)")
    parser.add_argument("--results-dir", type=Path, default=None,
                        help="where runs and summaries go (default: results/full for the "
                        "full reproduction and study, results/quick, or "
                        "results/custom-<digest of the options>)")
    parser.add_argument("--figures-dir", type=Path, default=None,
                        help="where the figures go (default: figures/ for the full default "
                        "reproduction, study and animations only, else the results dir)")
    parser.add_argument("--regenerate-experts", action="store_true",
                        help="retrain the 20 experts and overwrite data/experts_*.npz")
    parser.add_argument("--experts-only", action="store_true",
                        help="stop after loading (or retraining) the experts; prints their table")
    args = parser.parse_args(argv)
    with _signals_raise(restore_after_stop=False):  # after a Ctrl-C, another exits at once
        try:
            return _run_cli(args)
        except SweepInterrupted as stop:
            print(stop, file=sys.stderr)
            return 128 + stop.signum
        except RuntimeError as err:
            print(err, file=sys.stderr)
            return 1
        except (ValueError, TypeError) as err:  # bad option values: a usage error
            parser.error(str(err))


def cli_paths(job, seeds, episodes, settings, runs, results_dir=None, figures_dir=None):
    """Where a command-line job writes: (results_dir, figures_dir).

    `job` is "figure3", "quick", "sensitivity" or "animations"; `runs` the methods (or the
    sensitivity choices). Only the full default reproduction, study and animations write
    the committed figures/ (unless `figures_dir` says otherwise); --quick goes to
    results/quick, the full jobs' runs to results/full (shared: the study reuses the
    reproduction's default runs), and any other job to its own results/custom-<digest of
    its options>, so that rerunning the same command finds and resumes it.
    """
    defaults = {  # job -> (seeds, episodes, settings, runs) of its full default version
        "figure3": (FULL["seeds"], FULL["episodes"], list(SETTINGS), list(RUN_KINDS)),
        "sensitivity": (SENSITIVITY_SEEDS, FULL["episodes"], list(SETTINGS), list(SENSITIVITY)),
        "animations": (seeds, FULL["episodes"], list(ANIMATED), list(runs)),  # no seeds, runs
    }
    full_default = defaults.get(job) == (seeds, episodes, list(settings), list(runs))
    if results_dir is None:
        if full_default or job == "quick":
            results_dir = RESULTS_DIR / ("full" if full_default else "quick")
        else:
            key = json.dumps([job, seeds, episodes, list(settings), list(runs)])
            results_dir = RESULTS_DIR / f"custom-{hashlib.sha256(key.encode()).hexdigest()[:8]}"
    if figures_dir is None:
        figures_dir = FIGURES_DIR if full_default else results_dir
    return Path(results_dir), Path(figures_dir)


def _run_cli(args):
    """The body of `main` once the options are parsed."""
    job = ("quick" if args.quick else "sensitivity" if args.sensitivity
           else "animations" if args.animations else "figure3")
    preset = QUICK if args.quick else FULL
    default_seeds = SENSITIVITY_SEEDS if args.sensitivity else preset["seeds"]
    seeds = default_seeds if args.seeds is None else args.seeds
    episodes = preset["episodes"] if args.episodes is None else args.episodes
    settings = list(ANIMATED) if args.animations and args.settings == list(SETTINGS) \
        else args.settings
    runs = args.choices if args.sensitivity else args.methods
    results_dir, figures_dir = cli_paths(job, seeds, episodes, settings, runs,
                                         args.results_dir, args.figures_dir)
    start = time.perf_counter()
    if args.animations:
        _writable(figures_dir, "figures_dir")
        config = ExperimentConfig(episodes=_check_int(episodes, "episodes", 1))
        make_animations(figures_dir, settings, config=config)
        print(f"done in {time.perf_counter() - start:.0f}s; animations: {figures_dir}")
        return 0
    with _pool(_check_int(args.workers, "workers", 1)) as ex:
        expert_sets = None
        if args.experts_only or args.sensitivity or any(m in METHODS for m in args.methods):
            expert_sets = ensure_experts(settings, regenerate=args.regenerate_experts,
                                         executor=ex)
        if args.experts_only:
            print(format_experts(expert_sets))
            print(f"done in {time.perf_counter() - start:.0f}s")
            return 0
        sweep, table, name = ((run_sensitivity, format_sensitivity, "sensitivity.json")
                              if args.sensitivity else
                              (run_experiment, format_verdict, "summary.json"))
        result = sweep(settings, runs, seeds, episodes, executor=ex, results_dir=results_dir,
                       figures_dir=figures_dir, expert_sets=expert_sets)
    print(table(result))
    print(f"done in {time.perf_counter() - start:.0f}s; summary: {results_dir / name}; "
          f"figures: {figures_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
