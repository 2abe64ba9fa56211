"""The experts of Table 1: trained by DQN on their own dynamics, one demonstration each.

Paper Sec. 4: "we gather diverse optimal expert demonstrations ... using a DQN". Each of
the four panels of Figure 3 (SETTINGS) varies one parameter over five experts; each expert
is trained on its true reward, and one greedy episode is recorded. The demonstrations are
cached in data/experts_<setting>.npz (arrays states_0..4, float64 (T_p, obs_dim), the next
observations s_1..s_T; and a JSON string `meta` with each expert's parameters and scores).

    train_expert    -- one expert and its demonstration
    ExpertSet       -- the five demonstrations of a setting
    save_experts, load_experts, ensure_experts  -- the cache in data/
    write_experts, read_experts  -- any such file (the regime map's spread experts too)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path

import numpy as np

import dqn_numpy
import envs
from experiment import sweep

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
"""Cached expert demonstrations (committed)."""

SETTINGS = {
    "pendulum-length": ("Pendulum", "length"),
    "pendulum-mass": ("Pendulum", "mass"),
    "cartpole-length": ("CartPole", "length"),
    "cartpole-mass": ("CartPole", "masscart"),
}
"""The four panels of Figure 3: setting -> (environment, parameter varied in Table 1)."""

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
        sweep.check_int("episodes", self.episodes, 1)
        sweep.check_int("eval_episodes", self.eval_episodes, 1)
        sweep.check_int("demo_seed", self.demo_seed, 0)
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise TypeError(f"seeds must be a non-empty tuple of ints, got {self.seeds!r}")
        sweep.check_seeds("seeds", self.seeds)
        sweep.check_choice("pendulum_version", self.pendulum_version, envs.PENDULUM_VERSIONS)


def expert_params(setting):
    """Constructor parameters of the five experts of one setting (Table 1, via envs)."""
    return envs.expert_params(*SETTINGS[sweep.check_choice("setting", setting, SETTINGS)])


# ---------------------------------------------------------------------------------------
# Experts (paper Sec. 4: "we gather diverse optimal expert demonstrations ... using a DQN")
# ---------------------------------------------------------------------------------------
def train_expert(env_name, params, config=None):
    """Train one expert DQN on its own dynamics and true reward; record its demonstration.

    Each of ``config.seeds`` trains a DQN that keeps the best greedy checkpoint found
    during training (dqn_numpy.train); the seed whose agent evaluates best is kept. The
    demonstration is one greedy episode from ``reset(seed=config.demo_seed)``: the next
    observations s_1..s_T, the states an agent's reward sees.

    Returns (states (T, obs_dim), meta dict: parameters, training seed, greedy evaluation
    return, demonstration return and length, training wall time).
    """
    config = ExpertConfig() if config is None else config
    start = time.perf_counter()
    version = {"version": config.pendulum_version} if env_name == "Pendulum" else {}
    env = envs.make(env_name, **params, **version)
    eval_env = envs.make(env_name, **params, **version)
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


def write_experts(expert_set, path, **meta):
    """Write an ExpertSet to `path` as .npz (arrays `states_0..4` and a JSON string `meta`,
    which also holds `meta`'s keywords), atomically."""
    arrays = {f"states_{i}": s for i, s in enumerate(expert_set.states)}
    arrays["meta"] = np.array(json.dumps({"setting": expert_set.setting, **meta,
                                          "experts": list(expert_set.meta)}))
    sweep.atomic_write(path, lambda f: np.savez(f, **arrays))


def save_experts(expert_set, data_dir=DATA_DIR):
    """Write an ExpertSet to its cache file in `data_dir` (write_experts)."""
    write_experts(expert_set, expert_file(expert_set.setting, data_dir))


def load_experts(setting, data_dir=DATA_DIR):
    """Read and check the cached demonstrations of one setting (read_experts), those of
    Table 1; the remedy named for a bad file is ``--regenerate-experts``."""
    sweep.check_choice("setting", setting, SETTINGS)
    return read_experts(expert_file(setting, data_dir), setting, expert_params(setting),
                        f"retrain it with: python reproduce.py --regenerate-experts "
                        f"--experts-only --settings {setting}")


def read_experts(path, setting, params, remedy):
    """The ExpertSet of `setting` written to `path` by write_experts, checked against the
    experts' constructor `params` (one dict each).

    Raises FileNotFoundError when the file is absent; ValueError naming the file and
    `remedy` when it is damaged, or when its keys, shapes, values or parameters are not
    those expected.
    """
    env_name, _ = SETTINGS[sweep.check_choice("setting", setting, SETTINGS)]
    params = [dict(p) for p in params]
    obs_dim = envs.make(env_name).obs_dim
    try:
        with np.load(path, allow_pickle=False) as f:
            files = set(f.files)
            want = {"meta"} | {f"states_{i}" for i in range(len(params))}
            if files != want:
                raise ValueError(f"expected keys {sorted(want)}, got {sorted(files)}")
            meta = json.loads(str(f["meta"]))
            states = tuple(np.array(f[f"states_{i}"]) for i in range(len(params)))
    except FileNotFoundError:
        raise
    except Exception as err:  # truncated, empty, not a zip, bad JSON, wrong keys
        raise ValueError(f"demonstration file {path} is damaged ({type(err).__name__}: "
                         f"{err}); {remedy}") from None
    for i, s in enumerate(states):
        if s.ndim != 2 or s.shape[1] != obs_dim or s.shape[0] < 1 or s.dtype != np.float64:
            raise ValueError(f"demonstration file {path}: states_{i} must be float64 of shape "
                             f"(T >= 1, {obs_dim}), got {s.dtype} {s.shape}; {remedy}")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"demonstration file {path}: states_{i} has values that are not "
                             f"finite (NaN or inf); {remedy}")
    got = [m.get("params") for m in meta.get("experts", [])]
    if meta.get("setting") != setting or got != params:
        raise ValueError(f"demonstration file {path}: metadata is for {meta.get('setting')!r} "
                         f"with parameters {got}, expected {setting!r} with {params}; {remedy}")
    return ExpertSet(setting, states, tuple(meta["experts"]))


def ensure_experts(settings=tuple(SETTINGS), regenerate=False, executor=None, workers=None,
                   data_dir=DATA_DIR, config=None, progress=print):
    """Load the cached demonstrations of `settings`, training the missing ones (or every
    one with ``regenerate=True``) on `executor` (default: sweep.pool(workers)).

    Returns dict setting -> ExpertSet.
    """
    settings = sweep.check_names("settings", settings, SETTINGS)
    if not isinstance(regenerate, bool):
        raise TypeError(f"regenerate must be a bool, got {regenerate!r}")
    config = ExpertConfig() if config is None else config
    out, calls = {}, {}
    for setting in settings:
        if not regenerate and expert_file(setting, data_dir).exists():
            out[setting] = load_experts(setting, data_dir)
            continue
        for i, p in enumerate(expert_params(setting)):
            calls[setting, i] = (train_expert, (SETTINGS[setting][0], p, config))
    if not calls:
        return out

    def report(key, result):
        progress(f"expert {key[0]} {result[1]['params']}: eval return "
                 f"{result[1]['eval_return_mean']:.1f}, demo length {result[1]['demo_length']}")

    results, failures = sweep.execute(calls, executor, workers, report, progress,
                                      lambda: f"no expert set was saved to {data_dir}")
    if failures:
        raise RuntimeError("expert trainings failed: " + "; ".join(map(str, failures)))
    for setting in dict.fromkeys(s for s, _ in calls):
        n = len(expert_params(setting))
        expert_set = ExpertSet(setting, tuple(results[setting, i][0] for i in range(n)),
                               tuple(results[setting, i][1] for i in range(n)))
        save_experts(expert_set, data_dir)
        out[setting] = expert_set
    return out


def random_expert_set(setting, steps=40, seed=0):
    """Stand-in demonstrations for tests and quick looks: each Table 1 expert of `setting`
    plays `steps` steps (at most) of uniformly random actions from a seeded start."""
    rng = np.random.default_rng(seed)
    env_name = SETTINGS[sweep.check_choice("setting", setting, SETTINGS)][0]
    states, meta = [], []
    for params in expert_params(setting):
        env = envs.make(env_name, max_steps=sweep.check_int("steps", steps, 1), **params)
        policy = lambda obs: int(rng.integers(env.n_actions))  # noqa: E731
        states.append(dqn_numpy.rollout(env, policy, int(rng.integers(1000)))[0])
        meta.append({"params": params})
    return ExpertSet(setting, tuple(states), tuple(meta))
