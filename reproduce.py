"""The experiment of the paper [1]: Table 1 experts, SCOTIL vs SMMOTIL imitation, Figure 3.

smmotil.py holds the optimal-transport rewards; this file composes them with envs.py (the
dynamics) and dqn_numpy.py (the learner) into the paper's experiment, read top-down:
settings and configs, one run (`run_spec` says what it reads, `run` does it),
then `run_experiment`, whose loop over panels, methods and seeds, then summary, then figure,
is the whole reproduction. The experts of Table 1 are in experts.py, the machinery (saved
runs, pool, lock, signals) in sweep.py, the statistics in stats.py, the plots in figures.py,
the further studies in studies.py and the command line in cli.py.

Paper map (section -> function)
    Sec. 4, Table 1: experts and their demonstrations -> experts.py (ensure_experts)
    Sec. 3.3: a DQN on episode-end imitation rewards    -> imitate (controls: control)
    Figure 3: 4 panels x 10 seeds, mean +- std          -> run_experiment, figures.plot_figure3
    "SMMOTIL's mean rewards are constantly higher"     -> stats.summarize (bootstrap interval)

Run:  python reproduce.py --quick     (3 seeds x 100 episodes, into results/quick)
      python reproduce.py             (the full reproduction; writes figures/)
Test: pytest

References: [1] I. Sebag, S. Cohen, M. P. Deisenroth, On Combining Expert Demonstrations in
Imitation Learning via Optimal Transport, arXiv:2307.10810 (the others as in the README).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import sys
import time
from pathlib import Path

if __name__ == "__main__":  # a stop while the modules below load: one line, no traceback
    def _stop_while_starting(signum, frame):
        os.write(2, f"interrupted ({signal.Signals(signum).name}) while starting; nothing "
                    f"was written\n".encode())
        os._exit(128 + signum)

    for _signal in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_signal, _stop_while_starting)

import numpy as np

import dqn_numpy
import envs
import experts
import figures
import smmotil
import stats
import sweep
from experts import SETTINGS, ExpertSet, _make_env, ensure_experts, expert_params, load_experts

REPO_DIR = Path(__file__).resolve().parent
"""Folder of this file: every default path hangs off it, never off the working directory."""
RESULTS_DIR = REPO_DIR / "results"
"""Saved runs and the summaries of every sweep but the full one (not committed)."""
FIGURES_DIR = REPO_DIR / "figures"
"""The committed figures and summary of the full default reproduction."""

METHODS = stats.METHODS
"""The two imitation methods compared by the paper (Sec. 3.1 and 3.2): scotil, smmotil."""
CONTROLS = ("true_reward", "constant", "random", "true_reward_matched")
"""Reference curves without which Figure 3 cannot be read (not in the paper); see control."""
RUN_KINDS = METHODS + CONTROLS
GREEDY_SEEDS = (10_000, 10_001, 10_002)
"""Reset seeds of the final agent's greedy episodes, recorded with every imitation run (the
same start states for every run, so the targets study compares like with like)."""


# ---------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------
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
    """Last episodes whose mean true return is a run's final score (<= episodes)."""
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
        for name in ("final_window", "moving_window"):
            if getattr(self, name) > self.episodes:
                raise ValueError(f"{name} must be <= episodes ({self.episodes}), got "
                                 f"{getattr(self, name)}; lower {name} or raise episodes")
        sweep.check_choice("reward_transform", self.reward_transform, ("exp", "negative"))
        sweep.check_choice("smmotil_part", self.smmotil_part, ("agent", "tuple"))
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
    this dict (with the source of the code) decides when a saved run is reused.

    `group` is a setting for the imitation methods and an environment name for the
    controls (they live on the agent's dynamics, shared by both settings of an env).
    """
    env_name = SETTINGS[group][0] if method in METHODS else group
    spec = {"group": group, "method": method, "seed": seed, "episodes": config.episodes,
            "env": env_name, "params": dict(envs.PAPER_EXPERTS[env_name]["agent"])}
    if env_name == "Pendulum":
        spec["pendulum_version"] = config.pendulum_version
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
    env = _make_env(spec["env"], spec["params"], spec.get("pendulum_version"))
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
    config = dqn_numpy.DQNConfig(**{k: tuple(v) if isinstance(v, list) else v
                                    for k, v in spec["dqn"].items()})
    return dqn_numpy.train(env, config, spec["episodes"], reward_fn=reward_fn)


def imitate(method, setting, seed, config=None, expert_set=None):
    """Train an agent on the agent's dynamics from the imitation rewards of `method` alone
    (smmotil.imitation_reward_fn with the config's reward fields). Returns (history, agent)."""
    sweep.check_choice("method", method, METHODS)
    sweep.check_choice("setting", setting, SETTINGS)
    config = ExperimentConfig() if config is None else config
    expert_set = load_experts(setting) if expert_set is None else expert_set
    _check_expert_sets({setting: expert_set}, [setting])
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
        env = _make_env(spec["env"], spec["params"], spec.get("pendulum_version"))
        episodes = [dqn_numpy.rollout(env, agent.greedy_action, s)[0] for s in GREEDY_SEEDS]
        out["greedy_states"] = np.concatenate(episodes)
        out["greedy_lengths"] = np.array([len(e) for e in episodes], dtype=np.int64)
    out["seconds"] = np.array(time.perf_counter() - start)
    return out


def _code_files():
    """The source files a run executes: a saved run is reused only while all are unchanged."""
    modules = (sys.modules[__name__], experts, smmotil, envs, dqn_numpy)
    return [Path(m.__file__) for m in modules]


def make_task(group, method, seed, config, expert_set=None):
    """The sweep.Task of one run: its spec, the digests of its code, the arrays it saves."""
    spec = run_spec(group, method, seed, config, expert_set)
    n, obs_dim = config.episodes, envs.make(spec["env"]).obs_dim
    arrays = {"return": ("float64", (n,)), "length": ("int64", (n,)), "seconds": ("float64", ())}
    if method in METHODS:
        arrays["imitation_return"] = ("float64", (n,))
        arrays["greedy_states"] = ("float64", (None, obs_dim))
        arrays["greedy_lengths"] = ("int64", (len(GREEDY_SEEDS),))
    demos = None if expert_set is None or method not in METHODS else expert_set.states
    return sweep.Task(f"{group}__{method}__seed{seed:03d}", run_task, (spec, demos), spec,
                      sweep.source_digests(_code_files()), arrays)


def _final_score(config):
    return lambda arrays: (f"final return "
                           f"{float(np.mean(arrays['return'][-config.final_window:])):.1f}")


# ---------------------------------------------------------------------------------------
# Figure 3: every panel, method and seed; then the summary; then the figure
# ---------------------------------------------------------------------------------------
def run_experiment(settings=tuple(SETTINGS), methods=RUN_KINDS, seeds=10, episodes=None,
                   executor=None, results_dir=RESULTS_DIR, figures_dir=None, config=None,
                   expert_sets=None, progress=print, workers=None):
    """Run the reproduction of Figure 3 and summarise it.

    Every run is a pure function of its `run_spec`, computed on `executor` (any Executor;
    default: a process pool of `workers`) and saved to `results_dir` as it arrives; a run
    saved from the same spec and the same code is reused (SWEEP.md). One sweep at a time
    may use a results dir. ``summary.json`` goes to results_dir and figures_dir (default:
    results_dir), with the PNGs of Figure 3.

    Returns the summary dict (stats.summarize, plus the config, the code digests, the
    failures and the wall time). Raises RuntimeError, after every other run is saved, when
    some runs crashed; sweep.Interrupted on Ctrl-C or SIGTERM.
    """
    settings = sweep.check_names("settings", settings, SETTINGS)
    methods = sweep.check_names("methods", methods, RUN_KINDS)
    imitation_runs = any(m in METHODS for m in methods)
    with prepared(settings, seeds, config, episodes, executor, workers, progress, results_dir,
                  figures_dir, expert_sets, imitation_runs) as (seeds, config, results_dir,
                                                                figures_dir, expert_sets):
        start = time.perf_counter()
        tasks = {}
        for setting in settings:
            for method in methods:
                imitation = method in METHODS
                group = setting if imitation else SETTINGS[setting][0]  # controls once per env
                for seed in seeds:
                    tasks[group, method, seed] = make_task(
                        group, method, seed, config, expert_sets[setting] if imitation else None)
        results, failures, computed = sweep.run_tasks(tasks, results_dir, executor, workers,
                                                      progress, _final_score(config))
        panels = {}
        for setting in settings:
            runs = {}
            for method in methods:
                group = setting if method in METHODS else SETTINGS[setting][0]
                runs[method] = [results[group, method, seed] for seed in seeds
                                if (group, method, seed) in results]
            panels[setting] = {"env": SETTINGS[setting][0], "runs": runs}
        summary = stats.summarize(panels, seeds, config)
        summary["config"] = sweep.canonical(dataclasses.asdict(config))
        summary["code"] = sweep.source_digests(_code_files())
        summary["failures"] = [[*key, error] for key, error in failures]
        summary["computed_runs"] = computed                # runs computed by this call, and
        summary["seconds"] = time.perf_counter() - start  # its wall time
        sweep.write_json(summary, (results_dir, figures_dir), "summary.json")
        figures.plot_figure3(summary, figures_dir)
    if failures:
        raise RuntimeError("runs failed (group, method, seed, error): "
                           + "; ".join(map(str, failures)))
    return summary


@contextlib.contextmanager
def prepared(settings, seeds, config, episodes, executor, workers, progress, results_dir,
             figures_dir, expert_sets, experts_needed=True):
    """A sweep's set-up, checks first: its arguments checked, its results dir locked, then
    its demonstrations loaded (the missing ones trained) and checked against `settings`.
    Yields (seeds, config, results_dir, figures_dir, expert_sets)."""
    seeds, config, results_dir, figures_dir = _check_sweep(seeds, config, episodes, executor,
                                                           progress, results_dir, figures_dir)
    with sweep.lock(results_dir, progress):
        if experts_needed:
            if expert_sets is None:
                expert_sets = ensure_experts(settings, executor=executor, workers=workers,
                                             progress=progress)
            _check_expert_sets(expert_sets, settings)
        yield seeds, config, results_dir, figures_dir, expert_sets


def _check_sweep(seeds, config, episodes, executor, progress, results_dir, figures_dir):
    """The checked (seeds, config, results_dir, figures_dir) of a sweep's arguments."""
    if config is not None and not isinstance(config, ExperimentConfig):
        raise TypeError(f"config must be an ExperimentConfig or None, got "
                        f"{type(config).__name__}")
    config = ExperimentConfig() if config is None else config
    if episodes is not None:
        config = dataclasses.replace(config, episodes=sweep.check_int("episodes", episodes, 1))
    results_dir, figures_dir = sweep.check_sweep_args(executor, progress, results_dir,
                                                      figures_dir)
    return sweep.check_seeds("seeds", seeds), config, results_dir, figures_dir


def _check_expert_sets(expert_sets, settings):
    """Each setting has an ExpertSet of that setting, with Table 1's count and dimension."""
    if not isinstance(expert_sets, dict):
        raise TypeError(f"expert_sets must be a dict setting -> ExpertSet, got "
                        f"{type(expert_sets).__name__}")
    for s in settings:
        if s not in expert_sets:
            raise ValueError(f"expert_sets has no demonstrations for {s!r}; it has "
                             f"{sorted(expert_sets)}")
        e = expert_sets[s]
        if not isinstance(e, ExpertSet):
            raise TypeError(f"expert_sets[{s!r}] must be an ExpertSet, got {type(e).__name__}")
        obs_dim = envs.make(SETTINGS[s][0]).obs_dim
        if e.setting != s or len(e.states) != len(expert_params(s)) or any(
                np.ndim(x) != 2 or np.shape(x)[1] != obs_dim for x in e.states):
            raise ValueError(f"expert_sets[{s!r}] must hold the {len(expert_params(s))} "
                             f"demonstrations of {s!r} ((T, {obs_dim}) arrays), got those "
                             f"of {e.setting!r} with shapes {[np.shape(x) for x in e.states]}")


def main(argv=None):
    """`python reproduce.py [--quick] ...`: reproduce Figure 3 (see --help). Returns the exit
    status: 0 done, 1 some runs failed or the results dir is busy, 2 a bad option, 130
    (SIGINT) or 143 (SIGTERM) interrupted, at whatever phase the signal came."""
    try:
        with sweep.interruptible():
            import cli

            return cli.run(argv)
    except sweep.Interrupted as stop:
        print(stop, file=sys.stderr)
        return stop.exit_code


if __name__ == "__main__":
    sys.exit(main())
