"""The figures: Figure 3 of the paper, the sensitivity forest plot, the targets scatter,
the regime map (with `expert_competence`, the number by which it marks a failing expert) and
its picture of one cell, the weights study, and two helpers the notebook's figures use
(`break_at_wraps`, `parameter_label`).

Each plot function takes the JSON-ready dict that figure3.py, studies.py, regime.py or
weights.py saved and returns a matplotlib Figure; given a folder, it also writes the PNG
there atomically. So a figure is redrawn from `figures/*.json` without rerunning anything:
`load_saved` reads one, `redraw` redraws every PNG of a folder from its JSON.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np

from experiment import experts, sweep

STYLE = {"smmotil": ("SMMOTIL", "C0", "-"), "scotil": ("SCOTIL", "C1", "-"),
         "true_reward_matched": ("DQN on true reward, matched scale", "k", "-"),
         "true_reward": ("DQN on true reward, scale 1 (extra)", "C4", "--"),
         "constant": ("constant reward", "C2", ":"), "random": ("random policy", "C7", "-")}
"""Label, colour and line style of each run kind. Dotted lines are drawn thicker and on top,
so the constant reward stays visible where it equals another run kind (CartPole's true
reward is 1 per step, so there it is the matched true reward); such a duplicate curve gets no
band of its own, so its twin's band keeps its colour."""

PARAMETERS = {("Pendulum", "length"): ("l", "m", "rod length"),
              ("Pendulum", "mass"): ("m", "kg", "rod mass"),
              ("Pendulum", "gravity"): ("g", "m/s²", "gravity"),
              ("CartPole", "length"): ("l", "m", "half the pole length"),
              ("CartPole", "masscart"): ("m_c", "kg", "cart mass"),
              ("CartPole", "masspole"): ("m_p", "kg", "pole mass"),
              ("CartPole", "gravity"): ("g", "m/s²", "gravity")}
"""Symbol, unit and meaning of each env parameter, as envs.py defines them."""


def parameter_label(env_name, params):
    """Legend text for env parameters: ``{"length": 0.3, "mass": 1.0}`` of "Pendulum" ->
    ``"l = 0.3 m, m = 1 kg"``; ValueError for a parameter PARAMETERS does not name."""
    parts = []
    for key, value in params.items():
        if (env_name, key) not in PARAMETERS:
            raise ValueError(f"params: no symbol for {env_name!r} parameter {key!r}; known: "
                             f"{sorted(k for e, k in PARAMETERS if e == env_name)}")
        symbol, unit, _ = PARAMETERS[env_name, key]
        parts.append(f"{symbol} = {value:g} {unit}")
    return ", ".join(parts)


def break_at_wraps(theta, *others):
    """`theta` (T,), an angle wrapped into [−π, π], and arrays of length T, each with a NaN
    inserted between steps t and t + 1 wherever |θ[t+1] − θ[t]| > π: there the angle crossed
    ±π, and a plotted line breaks instead of crossing the panel. No true step turns by more
    than π (Pendulum's |θ̇| <= 8 rad/s turns it <= 0.4 rad a step). Returns the tuple
    (theta, *others) of float arrays of length T + (number of wraps)."""
    theta = np.asarray(theta, dtype=float)
    arrays = [np.asarray(a, dtype=float) for a in others]
    if theta.ndim != 1 or any(a.shape != theta.shape for a in arrays):
        raise ValueError(f"theta must be 1-D and others of its shape, got shapes "
                         f"{[theta.shape] + [a.shape for a in arrays]}")
    cuts = np.flatnonzero(np.abs(np.diff(theta)) > np.pi) + 1     # first index after a wrap
    return tuple(np.insert(a, cuts, np.nan) for a in (theta, *arrays))


def load_saved(path, command, code_files=()):
    """A JSON that a command saved (e.g. figures/summary.json), or ValueError naming the
    file and the command that recreates it when it is missing or damaged. Prints a note
    when any of `code_files` differs from the code the JSON records it was made with."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path} is missing: recreate it with `{command}`") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path} is damaged ({type(err).__name__}: {err}); recreate it "
                         f"with `{command}`") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} is damaged (not a JSON object); recreate it with `{command}`")
    today = sweep.code_digests(code_files)
    changed = sorted(k for k, v in data.get("code", {}).items() if today.get(k, v) != v)
    if changed:
        print(f"note: {path.name} was computed with other code ({', '.join(changed)} changed "
              f"since); `{command}` recomputes it with today's code")
    return data


def save_figure(fig, path):
    """Write `fig` as a PNG at `path`, atomically."""
    sweep.atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=90))


def plot_figure3(summary, figures_dir=None):
    """The four panels of Figure 3: mean ± std over seeds of the moving true return, one
    legend below the panels; a panel where two run kinds have the same curve says so.

    Writes ``figure3_<setting>.png`` per setting and ``figure3.png`` (all panels) to
    `figures_dir` when given; returns the Figure of all panels.
    """
    from matplotlib.figure import Figure

    def draw(ax, setting, entry):
        curves = {}
        for m, stats in entry["methods"].items():
            label, colour, style = STYLE[m]
            mean, std = np.array(stats["curve_mean"]), np.array(stats["curve_std"])
            x = np.arange(1, len(mean) + 1)
            on_top = style == ":"
            ax.plot(x, mean, style, color=colour, label=label, lw=2.4 if on_top else 1.5,
                    zorder=3 if on_top else 2)
            if not any(np.array_equal(mean, c) for c in curves.values()):
                ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.15, lw=0)
            curves[m] = mean
        same = [f"{STYLE[a][0]} = {STYLE[b][0]}" for a, b in itertools.combinations(curves, 2)
                if np.array_equal(curves[a], curves[b])]
        ax.set_title("\n".join([setting, *same]), fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylabel(f"true return, moving mean ({summary['config']['moving_window']:.0f} ep.)")

    items = list(summary["settings"].items())
    cols = min(2, len(items))
    rows = -(-len(items) // cols)
    fig = Figure(figsize=(6 * cols, 4 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, (setting, entry) in zip(axes, items):
        draw(ax, setting, entry)
        if figures_dir is not None:
            single = Figure(figsize=(6, 4.8), layout="constrained")
            draw(single.subplots(), setting, entry)
            single.legend(loc="outside lower center", ncols=2, fontsize=8)
            save_figure(single, Path(figures_dir) / f"figure3_{setting}.png")
    for ax in axes[len(items):]:
        ax.set_visible(False)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3,
               fontsize=9)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "figure3.png")
    return fig


CHOICE_LABELS = {"default": "default", "beta=0.2": "sharpness β = 0.2",
                 "beta=5": "sharpness β = 5", "negative cost": "reward −n·c (literal)",
                 "full tuple": "SMMOTIL: full-tuple cost", "Pendulum-v1": "agent on Pendulum-v1",
                 "exact pool": "SCOTIL: exact pool", "K=5": "K = 5 directions",
                 "imitation reward": "scored on the imitation reward"}
"""The row label of each choice of the sensitivity study (studies.SENSITIVITY says what each means)."""


def axis_limits(intervals, factor=4.0):
    """The x limits (low, high) of a forest plot: the span of 0 and of the intervals, leaving
    out an interval whose largest |end| exceeds `factor` times the median of those (it would
    squash the others; the plot draws it clipped, its value written), with a margin of 10 %
    of the span on each side. `intervals` is a list of (low, high)."""
    ends = np.asarray(intervals, dtype=float)                               # (rows, 2)
    reach = np.max(np.abs(ends), axis=1)                                    # (rows,)
    kept = ends[reach <= factor * np.median(reach)]
    low, high = min(0.0, kept[:, 0].min()), max(0.0, kept[:, 1].max())
    return low - 0.1 * (high - low), high + 0.1 * (high - low)


def plot_sensitivity(study, figures_dir=None):
    """Forest plot: per panel, SMMOTIL − SCOTIL of the final score with its interval, one
    row per choice the panel has (CHOICE_LABELS); filled red where the interval excludes 0,
    open blue where it does not. Each panel's x axis spans its own intervals (axis_limits);
    an interval far beyond the others is clipped at the edge, an arrow there and its value
    written beside it. A panel names its rows when they differ from its left neighbour's.
    Writes ``sensitivity.png``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    n_rows = max(len(cells) for cells in study["cells"].values())
    fig = Figure(figsize=(3.2 * len(study["cells"]) + 0.8, 0.35 * n_rows + 1.8),
                 layout="constrained")
    axes = fig.subplots(1, len(study["cells"]), squeeze=False)[0]
    left, clipped = None, False
    for ax, (setting, cells) in zip(axes, study["cells"].items()):
        rows = [c for c in study["choices"] if c in cells]
        xlim = axis_limits([(cells[c]["ci_low"], cells[c]["ci_high"]) for c in rows])
        for row, c in enumerate(rows):
            t = cells[c]
            significant = t["ci_low"] > 0 or t["ci_high"] < 0
            colour = "C3" if significant else "C0"
            mfc = colour if significant else "white"
            if xlim[0] <= t["difference"] <= xlim[1]:
                low, high = max(t["ci_low"], xlim[0]), min(t["ci_high"], xlim[1])
                ax.errorbar(t["difference"], row, xerr=[[t["difference"] - low],
                                                        [high - t["difference"]]],
                            fmt="o", color=colour, mfc=mfc, capsize=2)
            else:                                   # clipped: an arrow at the edge, the value
                right = int(t["difference"] > xlim[1])      # 1: beyond the right edge
                clipped = True
                ax.plot(xlim[right], row, ">" if right else "<", color=colour, mfc=mfc,
                        clip_on=False)
                ax.annotate(f"{t['difference']:+.0f} [{t['ci_low']:+.0f}, {t['ci_high']:+.0f}]",
                            (xlim[right], row), xytext=(-6 if right else 6, 7),
                            textcoords="offset points", ha="right" if right else "left",
                            fontsize=7, color=colour)
        ax.set_xlim(*xlim)
        ax.set_yticks(range(len(rows)), [CHOICE_LABELS[c] for c in rows]
                      if rows != left else [], fontsize=8)
        ax.set_ylim(len(rows) - 0.5, -0.5)                  # first choice on top
        left = rows
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(setting, fontsize=9)
        ax.set_xlabel("SMMOTIL − SCOTIL, final score")
    level = f"{100 * study['confidence']:.0f} % interval"
    handles = [Line2D([], [], color="C3", marker="o", label=f"{level} excludes 0"),
               Line2D([], [], color="C0", marker="o", mfc="white", label=f"{level} contains 0")]
    handles += [Line2D([], [], color="0.3", marker=">", ls="",
                       label="beyond the axis: its value and interval written")] * clipped
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=8)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "sensitivity.png")
    return fig


def plot_targets(study, figures_dir=None):
    """Each imitation run as a point (sliced W2² of its final agent to the experts' mixture,
    to their barycenter), coloured by method, one panel per setting; on the dashed diagonal
    an agent is equally near both targets, below it nearer the barycenter (SMMOTIL's
    target), above it nearer the mixture (SCOTIL's). One legend for all panels.
    Writes ``targets.png``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    items = list(study["panels"].items())
    fig = Figure(figsize=(3.3 * len(items), 3.9), layout="constrained")
    axes = fig.subplots(1, len(items), squeeze=False)[0]
    kinds = {}
    for ax, (name, entry) in zip(axes, items):
        top = 0.0
        for m, r in entry["runs"].items():
            label, colour, _ = STYLE[m]
            ax.scatter(r["to_mixture"], r["to_barycenter"], s=14, color=colour, label=label)
            kinds[m] = Line2D([], [], ls="", marker="o", ms=4, color=colour,
                              label=f"{label}'s final agent (one per seed)")
            top = max(top, max(r["to_mixture"]), max(r["to_barycenter"]))
        ax.plot([0, top], [0, top], "--", color="0.6", lw=0.8)
        ax.text(0.97, 0.04, "nearer the\nbarycenter", transform=ax.transAxes, ha="right",
                va="bottom", fontsize=7, color="0.45")
        ax.text(0.04, 0.96, "nearer the\nmixture", transform=ax.transAxes, ha="left",
                va="top", fontsize=7, color="0.45")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("SW2² to the mixture")
        ax.set_ylabel("SW2² to the barycenter")
    handles = [*kinds.values(), Line2D([], [], ls="--", color="0.6", lw=0.8,
                                       label="equally near both targets")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "targets.png")
    return fig


KNOB_MARKERS = {"table 1": "o", "ablation": "s", "cut": "v", "spread": "D", "spread + cut": "^"}
"""The marker of each knob (regime.Cell.knob) on the regime map."""
ENV_COLOURS = {"Pendulum": "C0", "CartPole": "C1"}
"""The colour of each environment on the regime map."""
FAILING = 0.5
"""An expert fails its task when its competence (`expert_competence`) is below this."""


def expert_competence(returns, random, true_reward):
    """The competence of a set of experts: the lowest expert return, normalised between the
    random policy and the true-reward DQN of the experts' environment,

        min_p (R_p − R_random) / (R_DQN − R_random),

    so 0 is the random policy's return and 1 the DQN's (above 1: better than the DQN).
    `returns` are the experts' greedy evaluation returns (a regime cell's
    "expert_eval_returns"); `random` and `true_reward` the final means of those two controls
    (its study's "scale"). A cell whose competence is below FAILING has a failing expert."""
    returns = np.asarray(returns, dtype=float)
    if returns.ndim != 1 or returns.size == 0 or not np.all(np.isfinite(returns)):
        raise ValueError(f"returns must be a non-empty 1-D array of finite returns, got {returns!r}")
    if not (math.isfinite(random) and math.isfinite(true_reward)) or true_reward == random:
        raise ValueError(f"random and true_reward must be finite and differ, got random = "
                         f"{random!r}, true_reward = {true_reward!r}")
    return float(np.min((returns - random) / (true_reward - random)))


def cell_label(entry):
    """A regime cell's readable name: its environment and varied parameter, then what was done
    to Table 1's experts, e.g. "CartPole, half the pole length: experts spread ×2, one cut to
    8 states"."""
    env_name, key = experts.SETTINGS[entry["setting"]]
    knobs = {"table 1": "Table 1's experts",
             "ablation": "Table 1's without the failing expert",
             "cut": f"one expert cut to {entry['cut']} states",
             "spread": f"experts spread ×{entry['spread']}",
             "spread + cut": f"experts spread ×{entry['spread']}, one cut to {entry['cut']} states"}
    return f"{env_name}, {PARAMETERS[env_name, key][2]}: {knobs[entry['knob']]}"


def spread_apart(positions, gap):
    """Positions in [0, 1] (axes fraction), moved as little as a left-to-right sweep and a
    right-to-left sweep need for neighbours to be at least `gap` apart, their order kept;
    returns them in their given order."""
    order = np.argsort(positions, kind="stable")
    p = np.asarray(positions, dtype=float)[order]
    lo, hi = gap / 2, 1 - gap / 2
    for i in range(len(p)):                                         # push right
        p[i] = max(p[i], lo if i == 0 else p[i - 1] + gap)
    for i in reversed(range(len(p))):                               # then back from the edge
        p[i] = min(p[i], hi if i == len(p) - 1 else p[i + 1] - gap)
    out = np.empty_like(p)
    out[order] = p
    return out


def plot_regime(study, figures_dir=None):
    """The regime map (regime.run_regime's dict) against the targets' separation (log
    scale): top, SMMOTIL − SCOTIL of the final score over the environment's scale
    (|true-reward DQN − random policy|, regime.SCALE); bottom, SMMOTIL − SCOTIL of
    d(barycenter) − d(mixture) of the final agents (below 0: SMMOTIL's agents relatively
    nearer the barycenter). Intervals at the study's level; one marker per knob, one colour
    per environment, filled where the interval excludes 0, ringed in red where an expert
    fails (`expert_competence` of the cell's "expert_eval_returns" below FAILING; a cell
    whose experts have no evaluated return, as experts.random_expert_set's, is not ringed).
    Each cell is numbered, in order of separation, in a strip above the top row, a line to
    its point; the one legend names each number (`cell_label`) and reads the markers.
    Writes ``regime.png``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    level = f"{100 * study.get('confidence', 0.95):.0f} % interval"
    fig = Figure(figsize=(11, 7), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    order = sorted(study["cells"], key=lambda name: study["cells"][name]["separation"])
    handles, tops = [], []
    for name, e in study["cells"].items():
        env_name = experts.SETTINGS[e["setting"]][0]
        scale = study["scale"][env_name]
        unit = abs(scale["true_reward"] - scale["random"]) or 1.0  # 0 only in a too-short run
        returns = e.get("expert_eval_returns")     # None for experts never evaluated
        failing = (returns is not None and None not in returns and expert_competence(
            returns, scale["random"], scale["true_reward"]) < FAILING)
        colour, x, marker = ENV_COLOURS[env_name], e["separation"], KNOB_MARKERS[e["knob"]]
        for ax, t, u in ((top, e["score"], unit), (bottom, e["nearness"], 1.0)):
            y, low, high = t["difference"] / u, t["ci_low"] / u, t["ci_high"] / u
            filled = t["ci_low"] > 0 or t["ci_high"] < 0
            ax.errorbar(x, y, yerr=[[y - low], [high - y]], fmt=marker, color=colour,
                        capsize=2, ms=6, mfc=colour if filled else "white", zorder=3)
            if failing:
                ax.plot(x, y, "o", ms=14, mfc="none", mec="C3", mew=1.5, zorder=2)
        tops.append((order.index(name), x, e["score"]["ci_high"] / unit, colour))
        handles.append((order.index(name), Line2D(
            [], [], ls="", marker=marker, color=colour, mfc="white",
            label=f"{order.index(name) + 1}  {cell_label(e)}")))
    for ax in (top, bottom):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xscale("log")
    xs = [x for _, x, _, _ in tops]
    top.set_xlim(min(xs) / 1.3, max(xs) * 1.3)
    low, high = top.get_ylim()
    top.set_ylim(low, high + 0.3 * (high - low))            # a strip for the cells' numbers
    # the numbers: above the cells, moved apart along x where cells crowd, a line to each
    lo, hi = np.log(top.get_xlim())
    at = spread_apart([(np.log(x) - lo) / (hi - lo) for _, x, _, _ in tops], gap=0.03)
    for (i, x, y, colour), a in zip(tops, at):
        top.annotate(str(i + 1), (x, y), xytext=(a, 0.93), textcoords="axes fraction",
                     ha="center", va="center", fontsize=7, color=colour, fontweight="bold",
                     arrowprops=dict(arrowstyle="-", color="0.6", lw=0.6, shrinkA=4, shrinkB=2))
    top.set_ylabel("SMMOTIL − SCOTIL, final score\n/ |true-reward DQN − random policy|")
    bottom.set_ylabel("SMMOTIL − SCOTIL of\nd(barycenter) − d(mixture), SW2²")
    bottom.set_xlabel("separation of the targets: SW2²(mixture, barycenter), standardised")
    keys = [h for _, h in sorted(handles, key=lambda item: item[0])]
    keys += [Line2D([], [], ls="", marker="o", color="0.3", label=f"filled: the {level} excludes 0"),
             Line2D([], [], ls="", marker="o", color="0.3", mfc="white",
                    label=f"hollow: the {level} contains 0"),
             Line2D([], [], ls="", marker="o", ms=11, mfc="none", mec="C3", mew=1.5,
                    label=f"ringed: an expert fails (competence < {FAILING:g}; competence:\n"
                          "lowest expert return, random policy 0, true-reward DQN 1)")]
    fig.legend(handles=keys, fontsize=7, loc="outside right upper",
               title="cells, in order of separation", title_fontsize=7)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "regime.png")
    return fig


def plot_picture(study):
    """The regime map's pictured cell (regime.PICTURED) in the plane of its demonstrations'
    first two principal directions: each method's final agents (every seed's greedy states),
    then the mixture's and the barycenter's points on top of them. Returns the Figure."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    pic = study["picture"]
    fig = Figure(figsize=(6, 5.2), layout="constrained")
    ax = fig.subplots()
    for m, seeds in pic["agents"].items():
        label, colour, _ = STYLE[m]
        ax.scatter(*np.transpose(np.concatenate(seeds)), s=5, color=colour, alpha=0.3, lw=0,
                   label=f"{label}'s final agents", zorder=1)
    ax.scatter(*np.transpose(pic["mixture"]), s=12, color="0.35", edgecolors="white",
               linewidths=0.4, label="mixture (SCOTIL's target)", zorder=2)
    ax.scatter(*np.transpose(pic["barycenter"]), s=28, marker="X", color="k",
               edgecolors="white", linewidths=0.5, label="barycenter (SMMOTIL's target)",
               zorder=3)
    share = pic["explained"]
    ax.set_xlabel(f"first principal direction ({share[0]:.0%} of the variance)")
    ax.set_ylabel(f"second principal direction ({share[1]:.0%})")
    ax.set_title(f"{cell_label(study['cells'][pic['cell']])}\n"
                 "the two targets and where each method's agents end", fontsize=9)
    handles = [Line2D([], [], ls="", marker="o", ms=4, color=STYLE[m][1],
                      label=f"{STYLE[m][0]}'s final agents") for m in pic["agents"]]
    handles += [Line2D([], [], ls="", marker="o", ms=4, color="0.35",
                       label="mixture (SCOTIL's target)"),
                Line2D([], [], ls="", marker="X", ms=7, color="k", mec="white",
                       label="barycenter (SMMOTIL's target)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=8)
    return fig


WEIGHTS_STYLE = {"weights, on the mixture": ("C1", "o"),
                 "weights, on the barycenter": ("C0", "o"),
                 "geometry, by length": ("C1", "s"), "geometry, equal": ("C0", "s")}
"""Colour and marker of each pair of the weights study (weights.PAIRS): orange where the
pair's other factor is SCOTIL's (mixture, or by length), blue SMMOTIL's; circles compare
weights, squares geometry."""
TARGET_STYLE = {"mixture, by length": ("C1", "o"), "mixture, equal": ("C1", "^"),
                "barycenter, by length": ("C0", "^"), "barycenter, equal": ("C0", "o")}
"""Colour and marker of each target of the weights study (weights.TARGETS): orange the
mixture, blue the barycenter; circles the paper's weights, triangles the other."""


def plot_weights(study, figures_dir=None):
    """The weights study (weights.run_weights's dict), one column per cell: top, b − a of
    the final score for each pair of targets sharing a factor (weights.PAIRS), with its
    interval at the study's level, filled where it excludes 0, ringed in red where it
    survives Holm across the study; middle, the standardised SW2² from the ideal expert's
    states to each target (log scale); bottom, from each target's final agents to the
    ideal expert's states (mean over seeds, with its interval). Writes ``weights.png``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    names = list(study["cells"])
    fig = Figure(figsize=(max(7.0, 1.3 * len(names) + 3.0), 8.5), layout="constrained")
    top, middle, bottom = fig.subplots(3, 1, sharex=True)
    level = f"{100 * study.get('confidence', 0.95):.0f} % interval"
    for i, name in enumerate(names):
        e = study["cells"][name]
        for j, (pair, t) in enumerate(e["pairs"].items()):
            colour, marker = WEIGHTS_STYLE[pair]
            x, y = i + (j - 1.5) * 0.15, t["difference"]
            filled = t["ci_low"] > 0 or t["ci_high"] < 0
            top.errorbar(x, y, yerr=[[y - t["ci_low"]], [t["ci_high"] - y]], fmt=marker,
                         color=colour, mfc=colour if filled else "white", capsize=2, ms=6)
            if t.get("holm_significant"):
                top.plot(x, y, "o", ms=13, mfc="none", mec="C3", mew=1.2)
        for j, target in enumerate(e["ideal_to_target"]):
            colour, marker = TARGET_STYLE[target]
            x = i + (j - 1.5) * 0.15
            middle.plot(x, e["ideal_to_target"][target], marker, color=colour, ms=6)
            r = e["to_ideal"][target]
            bottom.errorbar(x, r["mean"], yerr=[[r["mean"] - r["ci_low"]],
                                                [r["ci_high"] - r["mean"]]],
                            fmt=marker, color=colour, capsize=2, ms=6)
    top.axhline(0.0, color="k", lw=0.8)
    top.set_ylabel(f"final score b − a\n({level})")
    middle.set_yscale("log")
    middle.set_ylabel("SW2², ideal expert\nto the target")
    bottom.set_yscale("log")
    bottom.set_ylabel("SW2², the target's final\nagents to the ideal expert")
    bottom.set_xticks(range(len(names)),
                      [f"{n}\n{study['cells'][n]['demo_lengths']}" for n in names],
                      rotation=30, ha="right", fontsize=7)
    handles = [Line2D([], [], ls="", marker=m, color=c, label=f"{p}: "
                      f"{study['pairs'][p]['b']} − {study['pairs'][p]['a']}")
               for p, (c, m) in WEIGHTS_STYLE.items() if p in study["pairs"]]
    handles += [Line2D([], [], ls="", marker=m, color=c, label=t)
                for t, (c, m) in TARGET_STYLE.items()]
    handles.append(Line2D([], [], ls="", marker="o", ms=10, mfc="none", mec="C3",
                          label="significant after Holm"))
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=7)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "weights.png")
    return fig


def redraw(folder):
    """Redraw every PNG of this module in `folder` (e.g. figures/) from the JSON saved
    there: figure3*.png from summary.json, sensitivity.png, targets.png, regime.png,
    weights.png; a JSON that is absent is skipped. Returns the names of the JSON files drawn."""
    plots = {"summary.json": (plot_figure3, "python reproduce.py"),
             "sensitivity.json": (plot_sensitivity, "python reproduce.py --sensitivity"),
             "targets.json": (plot_targets, "python reproduce.py --targets"),
             "regime.json": (plot_regime, "python reproduce.py --regime"),
             "weights.json": (plot_weights, "python reproduce.py --weights")}
    drawn = []
    for name, (plot, command) in plots.items():
        if (Path(folder) / name).exists():
            plot(load_saved(Path(folder) / name, command), folder)
            drawn.append(name)
    return drawn
