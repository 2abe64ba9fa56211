"""Speed of smmotil side by side with its peers: Gymnasium, POT and a PyTorch DQN.

Every row times our code and a peer on the same inputs in one run on the same machine,
alternating the two in blocks so background load hits both alike, and reports medians
after a warm-up and the ratio peer / ours (above 1: ours is faster).  The peers are
benchmark-only dependencies (requirements-dev.txt); a row whose peer is not importable
says so and has no ratio.

Rows and their targets
    env step, Pendulum / CartPole   ours vs Gymnasium ``env.unwrapped.step``   ratio >= 3
    DQN update (batch 32, 64-64)    ours vs PyTorch CPU, same net/loss/Adam    ratio >= 5
    greedy action                   ours vs PyTorch CPU                        ratio >= 2
    DQN update in float32           vs the same update in float64              ratio >= 1.3
    subnormal flush                 update with Adam's flush on vs off         ratio >= 1.3
    sliced_w2_costs                 ours vs ot.sliced_wasserstein_distance     ratio >= 2
    sliced_mw2_costs (P = 5)        vs sliced_w2_costs                         ratio >= 1/3
    sliced_mw2_costs scaling        unequal lengths, n = 1e2 .. 1e5 atoms      <= 3 s, <= 1 GB at 1e5
    end to end                      one imitation run; the full reproduction   per-run and 480 s budgets

Run: ``python -m experiment.benchmarks`` (prints the table, writes ``figures/benchmarks.json``);
``--quick`` for a rough look.  The smoke test in tests/test_benchmarks.py calls
``run(tiny=True)`` and checks the table's structure only: no test asserts a time.
``--quality-bars`` measures learning instead (`quality_bars`: 10 seeds per environment);
its numbers are in docs/RESULTS.md.

References (numbered as in the README): [6] POT, [13] Gymnasium, [15] PyTorch.
"""

import argparse
import concurrent.futures
import copy
import dataclasses
import datetime
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import dqn_numpy as dq
import envs
import smmotil
from experiment import experts, prepare, runs

OUTPUT = prepare.FIGURES_DIR / "benchmarks.json"
"""Where `main` writes the table (next to the figures the README shows)."""
BENCH_SEED = 0
"""Seed of every benchmark input (actions, states, directions, network)."""
OT_SHAPE = {"d": 4, "n": 200, "K": 50, "P": 5}
"""The reward benchmark's shape: state dim, atoms per trajectory, slices, experts."""
FULL_BUDGET_S = 480.0
"""The full reproduction (cached experts) must take at most 8 minutes on this machine."""


@dataclasses.dataclass(frozen=True)
class Sizes:
    """Repetition counts of one benchmark run."""

    repeats: int = 7
    """Timed blocks per implementation; the median block is reported."""
    env_steps: int = 20000
    """Steps per timed env block (episodes reset inside the block)."""
    dqn_calls: int = 2000
    """Updates per timed DQN block (greedy actions: ten times as many)."""
    ot_calls: int = 50
    """Reward evaluations per timed block."""
    subnormal_episodes: int = 150
    """Pendulum episodes trained without flushing before timing the subnormal flush."""
    e2e_episodes: int = 300
    """Episodes of the end-to-end imitation run (Pendulum, as in the full reproduction)."""


TINY = Sizes(repeats=1, env_steps=200, dqn_calls=20, ot_calls=2, subnormal_episodes=2,
             e2e_episodes=2)
"""Smoke-test sizes: structure only, the numbers mean nothing."""
QUICK = Sizes(repeats=3, env_steps=5000, dqn_calls=500, ot_calls=10, subnormal_episodes=60,
              e2e_episodes=60)
"""`--quick`: a rough look in a few seconds."""


def paired_median_us(ours, peer, repeats, number, per_call=1):
    """Median µs per unit of work of `ours` and `peer` (None: not timed), timed alternately.

    Each block calls the function `number` times; a call does `per_call` units of work
    (env steps, say).  One untimed warm-up call each first (caches, lazy imports).
    """
    fns = [f for f in (ours, peer) if f is not None]
    for f in fns:
        f()
    times = {id(f): [] for f in fns}
    for _ in range(repeats):
        for f in fns:
            t0 = time.perf_counter()
            for _ in range(number):
                f()
            times[id(f)].append((time.perf_counter() - t0) / (number * per_call) * 1e6)
    med = {k: statistics.median(v) for k, v in times.items()}
    return med[id(ours)], (None if peer is None else med[id(peer)])


def _row(item, ours_us, peer_us, target, meets, note=""):
    """One table row; `meets` is None (skipped) when the target needs a peer that is absent."""
    skipped = peer_us is None and "ratio" in target
    return {"item": item, "ours_us": ours_us, "peer_us": peer_us,
            "ratio": None if peer_us is None else peer_us / ours_us, "target": target,
            "meets": None if skipped else meets, "note": note}


# ---------------------------------------------------------------------------------------
# Environments: ours vs Gymnasium's unwrapped step, same parameters and actions
# ---------------------------------------------------------------------------------------
def _episode_loop(step, reset, actions, max_steps):
    """Play `actions`, resetting on termination or after `max_steps` (TimeLimit's job)."""
    def run():
        reset(seed=BENCH_SEED)
        t = 0
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            t += 1
            if terminated or truncated or t >= max_steps:
                reset()
                t = 0
    return run


def bench_envs(sizes):
    """Rows for Pendulum and CartPole steps (agent parameters of Table 1), resets included."""
    try:
        from gymnasium.envs.classic_control import CartPoleEnv, PendulumEnv
    except ImportError:
        CartPoleEnv = PendulumEnv = None
    rng = np.random.default_rng(BENCH_SEED)
    pendulum, cartpole = envs.Pendulum(), envs.CartPole()

    def gym_pendulum():
        peer = PendulumEnv()
        peer.l, peer.m = pendulum.length, pendulum.mass
        return peer

    # (ours, Gymnasium's unwrapped env, how an action index becomes Gymnasium's action)
    cases = [(pendulum, gym_pendulum if PendulumEnv else None,
              lambda i: np.array([pendulum.torques[i]])),   # Gymnasium takes torque arrays
             (cartpole, CartPoleEnv, lambda i: i)]
    rows = []
    for ours_env, make_peer, to_peer in cases:
        idx = rng.integers(ours_env.n_actions, size=sizes.env_steps).tolist()
        ours = _episode_loop(ours_env.step, ours_env.reset, idx, ours_env.max_steps)
        peer = None
        if make_peer is not None:
            peer_env = make_peer()
            peer = _episode_loop(peer_env.step, peer_env.reset, [to_peer(i) for i in idx],
                                 ours_env.max_steps)
        o, p = paired_median_us(ours, peer, sizes.repeats, 1, sizes.env_steps)
        rows.append(_row(f"{type(ours_env).__name__} step vs Gymnasium (µs/step)", o, p,
                         "ratio >= 3", p is not None and p / o >= 3,
                         "random actions, resets included" if p else
                         "skipped: gymnasium not importable"))
    return rows


# ---------------------------------------------------------------------------------------
# DQN: ours vs PyTorch CPU on the same network, loss, target and optimiser
# ---------------------------------------------------------------------------------------
def _filled_agent(config, obs_dim=4, n_actions=2):
    """An agent whose replay memory is full of random transitions."""
    agent = dq.DQNAgent(obs_dim, n_actions, config)
    rng = np.random.default_rng(BENCH_SEED)
    n = config.buffer_size
    agent.buffer.add(rng.normal(size=(n, obs_dim)), rng.integers(0, n_actions, n),
                     rng.normal(size=n), rng.normal(size=(n, obs_dim)), rng.random(n) < 0.05)
    return agent


def _timed_shares(run):
    """``(run(), wall seconds, seconds per part)`` where the parts are the env steps, the
    ε-greedy actions, the updates and the reward_fn calls of every ``dq.train`` inside
    ``run``, timed from outside by wrapping them (``train`` itself keeps no clocks)."""
    spent = dict.fromkeys(("env", "act", "learn", "reward"), 0.0)

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.perf_counter() - t0
        return wrapper

    class TimedEnv:
        """The env with a timed ``step``; every other attribute passes through."""

        def __init__(self, env):
            self._env, self.step = env, timed(env.step, "env")

        def __getattr__(self, name):
            return getattr(self._env, name)

    saved = dq.train, dq.DQNAgent.act, dq.DQNAgent.update

    def timed_train(env, config=None, episodes=300, reward_fn=None, eval_env=None):
        return saved[0](TimedEnv(env), config, episodes,
                        None if reward_fn is None else timed(reward_fn, "reward"), eval_env)

    dq.train, dq.DQNAgent.act = timed_train, timed(saved[1], "act")
    dq.DQNAgent.update = timed(saved[2], "learn")
    try:
        start = time.perf_counter()
        result = run()
        return result, time.perf_counter() - start, spent
    finally:
        dq.train, dq.DQNAgent.act, dq.DQNAgent.update = saved


def _torch_peer(agent):
    """update() and act(obs) of the same DQN in PyTorch (CPU, float32, one thread)."""
    import torch

    torch.set_num_threads(1)
    cfg, sizes = agent.config, agent.online.sizes
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(torch.nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    net = torch.nn.Sequential(*layers)
    tgt = copy.deepcopy(net)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, betas=(cfg.adam_beta1, cfg.adam_beta2),
                           eps=cfg.adam_eps)
    st = agent.buffer.stored()
    s = torch.tensor(st["obs"], dtype=torch.float32)
    s2 = torch.tensor(st["next_obs"], dtype=torch.float32)
    a = torch.tensor(st["action"])
    r = torch.tensor(st["reward"], dtype=torch.float32)
    nd = torch.tensor(1.0 - st["terminated"], dtype=torch.float32)
    gen = torch.Generator().manual_seed(BENCH_SEED)
    count = [0]

    def update():
        idx = torch.randint(0, len(r), (cfg.batch_size,), generator=gen)
        with torch.no_grad():
            q2 = tgt(s2[idx])
            if cfg.double_dqn:
                q2max = q2.gather(1, net(s2[idx]).argmax(dim=1, keepdim=True)).squeeze(1)
            else:
                q2max = q2.max(dim=1).values
            y = r[idx] + cfg.gamma * nd[idx] * q2max
        q = net(s[idx]).gather(1, a[idx, None]).squeeze(1)
        loss = torch.nn.functional.smooth_l1_loss(q, y, beta=cfg.huber_delta)
        opt.zero_grad()
        loss.backward()
        opt.step()
        count[0] += 1
        if count[0] % cfg.target_update_every == 0:
            tgt.load_state_dict(net.state_dict())

    def act(obs):
        with torch.no_grad():
            return int(net(torch.as_tensor(obs, dtype=torch.float32)).argmax())

    return update, act


def bench_dqn(sizes):
    """Rows for one update and one greedy action, and for the two speed tricks of dqn_numpy
    (DQNConfig.dtype float32 and Adam's subnormal flush)."""
    cfg = dq.DQNConfig()
    agent = _filled_agent(cfg)
    obs = np.array([0.01, -0.2, 0.03, 0.1])
    try:
        t_update, t_act = _torch_peer(agent)
        note = "PyTorch CPU float32, torch.set_num_threads(1)"
    except ImportError:
        t_update = t_act = None
        note = "skipped: torch not importable"
    n = sizes.dqn_calls
    o, p = paired_median_us(agent.update, t_update, sizes.repeats, n)
    rows = [_row("DQN update, double DQN (batch 32, 4-64-64-2, replay sampling incl.)", o, p,
                 "ratio >= 5", p is not None and p / o >= 5, note)]
    plain = _filled_agent(dataclasses.replace(cfg, double_dqn=False))
    o, p = paired_median_us(plain.update, t_update, sizes.repeats, n)
    rows.append(_row("DQN update, plain max target (peer: double DQN)", o, p, "ratio >= 5",
                     p is not None and p / o >= 5, note))
    o, p = paired_median_us(lambda: agent.greedy_action(obs), None if t_act is None else lambda: t_act(obs),
                            sizes.repeats, 10 * n)
    rows.append(_row("greedy action (one observation)", o, p, "ratio >= 2",
                     p is not None and p / o >= 2, note))
    # DQNConfig.dtype: the default float32 (as the peer) against float64
    wide = _filled_agent(dataclasses.replace(cfg, dtype="float64"))
    o, p = paired_median_us(_filled_agent(cfg).update, wide.update, sizes.repeats, n)
    rows.append(_row("DQN update in float32 (peer: the same in float64)", o, p, "ratio >= 1.3",
                     p / o >= 1.3, "DQNConfig.dtype"))
    # the subnormal flush (dqn_numpy.Adam.step): Adam state left to decay into subnormals
    # without it, then timed from that state with and without the flush
    _, sub_agent = dq.train(envs.Pendulum(), dataclasses.replace(
        cfg, flush_every=0, keep_best=False, eval_every=0), sizes.subnormal_episodes)
    moments = np.concatenate([sub_agent.optim.m, sub_agent.optim.v])
    n_sub = int(((moments != 0) & (np.abs(moments) < np.finfo(moments.dtype).tiny)).sum())
    off, on = _clone(sub_agent), _clone(sub_agent)
    for moment in (on.optim.m, on.optim.v):        # the flush, once, then every flush_every
        moment[np.abs(moment) < cfg.flush_threshold] = 0.0
    on.optim.flush_every = cfg.flush_every
    o, p = paired_median_us(on.update, off.update, sizes.repeats, max(1, n // 4))
    rows.append(_row("subnormal flush of Adam moments (peer: no flush)", o, p,
                     "ratio >= 1.3", p / o >= 1.3,
                     f"{n_sub} subnormal moments of {moments.size} after "
                     f"{sizes.subnormal_episodes} unflushed Pendulum episodes"))
    return rows


def _clone(agent):
    """An independent copy of ``agent``: weights, Adam state and replay contents."""
    twin = dq.DQNAgent(agent.obs_dim, agent.n_actions, agent.config)
    twin.online.params[...], twin.target.params[...] = agent.online.params, agent.target.params
    twin.optim.m[...], twin.optim.v[...], twin.optim.t = agent.optim.m, agent.optim.v, agent.optim.t
    twin.buffer.add(*agent.buffer.stored().values())
    return twin


# ---------------------------------------------------------------------------------------
# Rewards: per-state sliced costs vs POT's sliced Wasserstein distance
# ---------------------------------------------------------------------------------------
def bench_rewards(sizes):
    """Rows for sliced_w2_costs vs POT and sliced_mw2_costs vs sliced_w2_costs."""
    try:
        import ot
    except ImportError:
        ot = None
    d, n, K, P = (OT_SHAPE[k] for k in ("d", "n", "K", "P"))
    rng_data, rng_dirs = (np.random.default_rng(s) for s in np.random.SeedSequence(BENCH_SEED).spawn(2))
    agent = rng_data.normal(size=(n, d))
    expert = rng_data.normal(size=(n, d))
    experts = [rng_data.normal(loc=0.2 * p, size=(n, d)) for p in range(P)]
    theta = smmotil.sample_directions(K, d, rng_dirs)
    proj = np.ascontiguousarray(theta.T)
    sw = lambda: smmotil.sliced_w2_costs(agent, expert, theta)
    pot = None if ot is None else (
        lambda: ot.sliced_wasserstein_distance(agent, expert, projections=proj, p=2))
    o, p = paired_median_us(sw, pot, sizes.repeats, sizes.ot_calls)
    rows = [_row("sliced_w2_costs vs ot.sliced_wasserstein_distance (d=4, n=200, K=50)", o, p,
                 "ratio >= 2", p is not None and p / o >= 2,
                 "POT returns SW2 only; ours all n per-state costs" if p else
                 "skipped: POT not importable")]
    for part in ("agent", "tuple"):
        mw = lambda part=part: smmotil.sliced_mw2_costs(agent, experts, theta, part=part)
        o, p = paired_median_us(mw, sw, sizes.repeats, sizes.ot_calls)
        rows.append(_row(f"sliced_mw2_costs(part={part!r}, P=5) vs sliced_w2_costs", o, p,
                         "ratio >= 1/3", p / o >= 1 / 3, "within 3x of SCOTIL's cost"))
    return rows + _bench_mw2_scaling(sizes)


SCALING_N = (10**2, 10**3, 10**4, 10**5)
"""Atoms per measure of the scaling rows (the smoke test stops at 10**3)."""


def _bench_mw2_scaling(sizes):
    """sliced_mw2_costs with unequal lengths (agent n, experts n+1..n+5; d=4, K=50): best wall
    time of `sizes.repeats` calls (one at n = 10**5) and tracemalloc peak of the first call,
    against n log n from the smallest n."""
    import tracemalloc
    rows, base = [], None
    for n in [n for n in SCALING_N if sizes.repeats > 1 or n <= 10**3]:
        rng = np.random.default_rng(BENCH_SEED)
        agent = rng.normal(size=(n, 4))
        experts = [rng.normal(size=(n + p, 4)) for p in range(1, 6)]
        theta = smmotil.sample_directions(50, 4, rng)
        tracemalloc.start()
        smmotil.sliced_mw2_costs(agent, experts, theta)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        times = []
        for _ in range(1 if n >= 10**5 else sizes.repeats):
            start = time.perf_counter()
            smmotil.sliced_mw2_costs(agent, experts, theta)
            times.append(time.perf_counter() - start)
        t = min(times)
        base = base or (t, n * math.log(n))
        growth = (t / base[0]) / (n * math.log(n) / base[1])
        big = n >= 10**5
        rows.append({"item": f"sliced_mw2_costs unequal lengths, n={n}, P=5, K=50",
                     "ours_us": t * 1e6, "peer_us": None, "ratio": None,
                     "target": ("<= 3 s, <= 1 GB, " if big else "") + "growth <= 1.5 n log n",
                     "meets": growth <= 1.5 and (not big or (t <= 3.0 and peak <= 1e9)),
                     "note": f"peak {peak / 1e6:.1f} MB (input {6 * n * 4 * 8 / 1e6:.2f} MB); "
                             f"time / (n log n) = {growth:.2f} x that at n={SCALING_N[0]}"})
    return rows


# ---------------------------------------------------------------------------------------
# End to end: one imitation run, and the full reproduction as last measured
# ---------------------------------------------------------------------------------------
def bench_end_to_end(sizes):
    """One SMMOTIL run on Pendulum (lengths) with the time shares, and the full sweep.

    The per-run budget is what the full reproduction affords: FULL_BUDGET_S on the
    machine's cores shared by its runs. The full sweep is not rerun here; its wall time is
    read from ``figures/summary.json``, written by ``python reproduce.py``.
    """
    e = sizes.e2e_episodes  # the score windows shrink with a tiny run (smoke test)
    config = runs.ExperimentConfig(episodes=e)  # its windows shorten to a short run
    _, wall, parts = _timed_shares(lambda: runs.imitate("smmotil", "pendulum-length", 0, config))
    shares = ", ".join(f"{k} {100 * v / wall:.0f}%" for k, v in parts.items())
    summary_path = prepare.FIGURES_DIR / "summary.json"
    seeds = 10  # the full reproduction's
    n_runs = (len(experts.SETTINGS) * len(runs.METHODS)  # Figure 3: methods per setting,
              + len(envs.PAPER_EXPERTS) * len(runs.CONTROLS)) * seeds  # controls per env
    per_run_budget = FULL_BUDGET_S * (os.cpu_count() or 1) / n_runs * sizes.e2e_episodes / 300
    rows = [{"item": f"one SMMOTIL imitation run, Pendulum, {sizes.e2e_episodes} episodes (s)",
             "ours_us": wall * 1e6, "peer_us": per_run_budget * 1e6,
             "ratio": per_run_budget / wall, "target": "ratio >= 1 (per-run budget)",
             "meets": wall <= per_run_budget, "note": f"time shares: {shares}, rest overhead"}]
    if summary_path.exists():
        summary = json.loads(summary_path.read_text())
        full = summary.get("seconds")
        if full and summary.get("computed_runs") == n_runs:
            rows.append({"item": "full reproduction, python reproduce.py (s)",
                         "ours_us": full * 1e6, "peer_us": FULL_BUDGET_S * 1e6,
                         "ratio": FULL_BUDGET_S / full,
                         "target": f"ratio >= 1 ({FULL_BUDGET_S:.0f} s budget)",
                         "meets": full <= FULL_BUDGET_S,
                         "note": "read from figures/summary.json (last full run), not rerun"})
    return rows


# ---------------------------------------------------------------------------------------
# The DQN's quality bars (a measurement of learning, not of speed; run with --quality-bars)
# ---------------------------------------------------------------------------------------
QUALITY_BARS = {"CartPole": 195.0, "Pendulum": -200.0}
"""Greedy mean return over 10 episodes that >= 8 of 10 seeds must reach after 300 episodes."""
EVAL_SEED_OFFSET = 10_000
"""Evaluation reset seeds start at EVAL_SEED_OFFSET + seed, apart from training's."""


def quality_score(env_name, seed, episodes=300, eval_episodes=10):
    """Train a default DQNConfig(seed) on the agent's `env_name` (envs.make defaults:
    CartPole-v0 physics with 200 steps, Pendulum l = m = 1 with 5 torques) and return the
    greedy mean over `eval_episodes` of the agent `train` returns (its best checkpoint)."""
    _, agent = dq.train(envs.make(env_name), dq.DQNConfig(seed=seed), episodes)
    returns = dq.evaluate(agent, envs.make(env_name), eval_episodes, EVAL_SEED_OFFSET + seed)
    return float(returns.mean())


def quality_bars(seeds=range(10), episodes=300, eval_episodes=10, workers=1):
    """`quality_score` of every env of QUALITY_BARS and seed, the runs spread over `workers`
    processes (each run is a pure function of its arguments, so the numbers do not depend on
    `workers`); per env: its per-seed scores, how many reach the bar, and whether 80 % do."""
    seeds = [int(s) for s in seeds]
    tasks = [(env_name, seed) for env_name in QUALITY_BARS for seed in seeds]
    with concurrent.futures.ProcessPoolExecutor(workers) as pool:
        scores = list(pool.map(quality_score, *zip(*tasks), [episodes] * len(tasks),
                               [eval_episodes] * len(tasks)))
    results = []
    for i, (env_name, bar) in enumerate(QUALITY_BARS.items()):
        per_seed = scores[i * len(seeds):(i + 1) * len(seeds)]
        passed = sum(r >= bar for r in per_seed)
        results.append({"env": env_name, "bar": bar, "per_seed": per_seed, "passed": passed,
                        "met": passed >= math.ceil(0.8 * len(per_seed))})
    return results


def run(sizes=Sizes(), tiny=False):
    """All rows: env steps, DQN, rewards, end to end (the table of the README)."""
    sizes = TINY if tiny else sizes
    return bench_envs(sizes) + bench_dqn(sizes) + bench_rewards(sizes) + bench_end_to_end(sizes)


def format_table(rows):
    """The rows as a fixed-width text table (times in µs, end-to-end rows in s)."""
    out = [f"{'item':72s} {'ours':>10s} {'peer':>10s} {'ratio':>7s}  target"]
    for r in rows:
        scale = 1e-6 if r["item"].endswith("(s)") else 1.0
        peer = "-" if r["peer_us"] is None else f"{r['peer_us'] * scale:10.1f}"
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:7.2f}"
        verdict = {True: "met", False: "MISSED", None: "skipped"}[r["meets"]]
        out.append(f"{r['item']:72s} {r['ours_us'] * scale:10.1f} {peer:>10s} {ratio:>7s}  "
                   f"{r['target']} [{verdict}]{'  ' + r['note'] if r['note'] else ''}")
    return "\n".join(out)


def main(argv=None):
    """`python -m experiment.benchmarks [--quick] [--quality-bars] [--output PATH]`."""
    parser = argparse.ArgumentParser(prog="python -m experiment.benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (rough numbers)")
    parser.add_argument("--output", type=Path, default=OUTPUT, help=f"JSON file (default {OUTPUT})")
    parser.add_argument("--quality-bars", action="store_true",
                        help="instead of timing, measure the DQN's quality bars (10 seeds each, "
                             "one process per core)")
    args = parser.parse_args(argv)
    if args.quality_bars:
        for result in quality_bars(workers=os.cpu_count() or 1):
            print(f"{result['env']}: greedy means {[round(r, 1) for r in result['per_seed']]}; "
                  f"{result['passed']}/10 seeds >= {result['bar']} -> {'met' if result['met'] else 'MISSED'}")
        return 0
    rows = run(QUICK if args.quick else Sizes())
    print(format_table(rows))
    meta = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": " ".join(["python -m experiment.benchmarks", *(argv if argv is not None else sys.argv[1:])]),
            "machine": {"platform": platform.platform(), "processor": platform.machine(),
                        "cpus": os.cpu_count(), "python": platform.python_version(),
                        "numpy": np.__version__}}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps({**meta, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
