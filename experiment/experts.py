"""The experts of Table 1: trained by DQN on their own dynamics, one demonstration each.

Paper Sec. 4: "we gather diverse optimal expert demonstrations ... using a DQN". Each of
the four panels of Figure 3 (SETTINGS) varies one parameter over five experts; each expert
is trained on its true reward, and one greedy episode is recorded. The demonstrations are
cached in data/experts_<setting>.npz (arrays states_0..4, float64 (T_p, obs_dim), the next
observations s_1..s_T; and a JSON string `meta` with each expert's parameters and scores).

    train_expert    -- one expert and its demonstration
    ExpertSet       -- the five demonstrations of a setting
    write_experts, read_experts  -- any such file (the regime map's spread experts too)
    CachedSet, ensure_cached     -- one file of the cache in data/; load it or train it
    save_experts, load_experts, ensure_experts  -- Table 1's files in that cache
    ideal_set, ensure_ideal      -- the ideal experts: trained on the agent's own dynamics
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


@dataclasses.dataclass(frozen=True)
class CachedSet:
    """One file of the demonstration cache: which experts it holds and how lines name it."""

    setting: str
    """Key of SETTINGS: the experts' environment and the agent they are meant for."""
    params: tuple
    """The experts' constructor parameters, one dict each, in order."""
    path: Path
    """The .npz file (write_experts, read_experts)."""
    label: str
    """How a progress line names the set: its setting, or e.g. "pendulum-length spread 2"."""
    remedy: str
    """What a damaged or mismatched file's ValueError tells the user to do."""
    meta: dict = dataclasses.field(default_factory=dict)
    """Keywords written into the file's meta besides the experts' (e.g. {"spread": 2})."""
    timed: bool = False
    """True: a trained expert's progress line gives its training time too."""
    demo_seeds: tuple = None
    """Reset seed of each expert's demonstration; None: the ExpertConfig's demo_seed."""

    def load(self):
        """The ExpertSet in `path`, checked (read_experts): FileNotFoundError when absent."""
        return read_experts(self.path, self.setting, self.params, self.remedy)

    def save(self, expert_set):
        """Write `expert_set` to `path`, atomically (write_experts)."""
        write_experts(expert_set, self.path, **self.meta)


def ensure_cached(wanted, regenerate=False, executor=None, workers=None, config=None,
                  progress=print):
    """Load each CachedSet of `wanted` (dict key -> CachedSet), training the experts of the
    missing ones (or of every one with ``regenerate=True``) with train_expert (`config`:
    an ExpertConfig, default Table 1's) on `executor` (default: sweep.pool(workers)); a set
    is saved as soon as its experts are all trained, and a progress line names each expert.

    Returns dict key -> ExpertSet, in the order of `wanted`. Raises RuntimeError naming the
    trainings that failed (the sets they leave incomplete are not saved).
    """
    if not isinstance(regenerate, bool):
        raise TypeError(f"regenerate must be a bool, got {regenerate!r}")
    config = ExpertConfig() if config is None else config
    out, calls, done = {}, {}, {}
    for key, cached in wanted.items():
        if not regenerate and cached.path.exists():
            out[key] = cached.load()
            continue
        for i, p in enumerate(cached.params):
            cfg = config if cached.demo_seeds is None else dataclasses.replace(
                config, demo_seed=cached.demo_seeds[i])
            calls[key, i] = (train_expert, (SETTINGS[cached.setting][0], p, cfg))

    def report(call, result):
        (key, _), (_, meta) = call, result
        cached = wanted[key]
        done[call] = result
        progress(f"expert {cached.label} {meta['params']}: eval return "
                 f"{meta['eval_return_mean']:.1f}, demo length {meta['demo_length']}"
                 + (f", {meta['seconds']:.0f} s" if cached.timed else ""))
        n = len(cached.params)
        if all((key, j) in done for j in range(n)):
            out[key] = ExpertSet(cached.setting, tuple(done[key, j][0] for j in range(n)),
                                 tuple(done[key, j][1] for j in range(n)))
            cached.save(out[key])

    folders = ", ".join(sorted({str(c.path.parent) for c in wanted.values()}))
    _, failures = sweep.execute(calls, executor, workers, report, progress,
                                lambda: f"the expert sets saved so far are in {folders}")
    if failures:
        raise RuntimeError("expert trainings failed: " + "; ".join(map(str, failures)))
    return {key: out[key] for key in wanted}


def cached_set(setting, data_dir=DATA_DIR):
    """The CachedSet of Table 1's experts of `setting` in `data_dir`."""
    sweep.check_choice("setting", setting, SETTINGS)
    return CachedSet(setting, expert_params(setting), expert_file(setting, data_dir), setting,
                     f"retrain it with: python reproduce.py --regenerate-experts "
                     f"--experts-only --settings {setting}")


def save_experts(expert_set, data_dir=DATA_DIR):
    """Write a Table 1 ExpertSet to its cache file in `data_dir` (write_experts)."""
    cached_set(expert_set.setting, data_dir).save(expert_set)


def load_experts(setting, data_dir=DATA_DIR):
    """Read and check the cached demonstrations of one setting (read_experts), those of
    Table 1; the remedy named for a bad file is ``--regenerate-experts``."""
    return cached_set(setting, data_dir).load()


def ensure_experts(settings=tuple(SETTINGS), regenerate=False, executor=None, workers=None,
                   data_dir=DATA_DIR, config=None, progress=print):
    """Load the cached demonstrations of `settings`, training the missing ones (or every
    one with ``regenerate=True``): ensure_cached of their CachedSets in `data_dir`.

    Returns dict setting -> ExpertSet.
    """
    settings = sweep.check_names("settings", settings, SETTINGS)
    return ensure_cached({s: cached_set(s, data_dir) for s in settings}, regenerate,
                         executor, workers, config, progress)


IDEAL_DEMO_SEEDS = (2021, 2022, 2023, 2024, 2025)
"""Reset seeds of the ideal experts' demonstrations (Table 1's demo_seed first)."""


def ideal_set(env_name, data_dir=DATA_DIR):
    """The CachedSet of the ideal expert of `env_name`: an expert trained as Table 1's, on
    the agent's own dynamics (Table 1's agent parameters, envs.PAPER_EXPERTS), with one
    greedy demonstration from each reset seed of IDEAL_DEMO_SEEDS (one training per
    demonstration, as each Table 1 expert's). Its setting is the env's first of SETTINGS;
    the agent's parameters are the same in both of the env's settings."""
    sweep.check_choice("env_name", env_name, envs.PAPER_EXPERTS)
    setting = next(s for s, (e, _) in SETTINGS.items() if e == env_name)
    agent = dict(envs.PAPER_EXPERTS[env_name]["agent"])
    return CachedSet(setting, (agent,) * len(IDEAL_DEMO_SEEDS),
                     Path(data_dir) / f"experts_{env_name.lower()}-ideal.npz",
                     f"{env_name} ideal", "delete it and run `python reproduce.py --weights` "
                     "to retrain it", {"ideal": env_name}, timed=True,
                     demo_seeds=IDEAL_DEMO_SEEDS)


def ensure_ideal(env_names=tuple(envs.PAPER_EXPERTS), executor=None, workers=None,
                 data_dir=DATA_DIR, config=None, progress=print):
    """Load the cached ideal experts of `env_names`, training the missing ones as Table
    1's (ensure_cached). Returns dict env_name -> ExpertSet."""
    env_names = sweep.check_names("env_names", env_names, envs.PAPER_EXPERTS)
    return ensure_cached({e: ideal_set(e, data_dir) for e in env_names}, False, executor,
                         workers, config, progress)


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
