"""The figures: Figure 3 of the paper, the sensitivity forest plot, the targets scatter.

Each function takes the JSON-ready dict that figure3.py or studies.py saved (so a figure
can be redrawn from `figures/*.json` without rerunning anything; `load_saved` reads one)
and returns a matplotlib Figure; given a folder, it also writes the PNG there atomically.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from experiment import sweep

STYLE = {"smmotil": ("SMMOTIL", "C0", "-"), "scotil": ("SCOTIL", "C1", "-"),
         "true_reward_matched": ("DQN on true reward, matched scale", "k", "-"),
         "true_reward": ("DQN on true reward, scale 1 (extra)", "0.45", "--"),
         "constant": ("constant reward", "C2", "-"), "random": ("random policy", "C7", "-")}
"""Label, colour and line style of each run kind."""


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
    """The four panels of Figure 3: mean ± std over seeds of the moving true return.

    Writes ``figure3_<setting>.png`` per setting and ``figure3.png`` (all panels) to
    `figures_dir` when given; returns the Figure of all panels.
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
            save_figure(single, Path(figures_dir) / f"figure3_{setting}.png")
    for ax in axes[len(items):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "figure3.png")
    return fig


def plot_sensitivity(study, figures_dir=None):
    """Forest plot: per panel, SMMOTIL − SCOTIL of the final score with its interval, one
    row per choice; filled where the interval excludes 0. Writes ``sensitivity.png``."""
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
            colour = "C3" if significant else "C0"
            ax.errorbar(t["difference"], row, xerr=[[t["difference"] - t["ci_low"]],
                                                    [t["ci_high"] - t["difference"]]],
                        fmt="o", color=colour, mfc=colour if significant else "white", capsize=2)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(setting, fontsize=9)
        ax.set_xlabel("SMMOTIL − SCOTIL, final score")
    axes[0].set_yticks(range(len(choices)), choices, fontsize=8)
    axes[0].invert_yaxis()
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "sensitivity.png")
    return fig


def plot_targets(study, figures_dir=None):
    """Each imitation run as a point (sliced W2² of its final agent to the experts' mixture,
    to their barycenter), coloured by method, one panel per setting; the dashed diagonal is
    "equally near both". Writes ``targets.png``."""
    from matplotlib.figure import Figure

    items = list(study["panels"].items())
    fig = Figure(figsize=(3.3 * len(items), 3.3), layout="constrained")
    axes = fig.subplots(1, len(items), squeeze=False)[0]
    for ax, (name, entry) in zip(axes, items):
        top = 0.0
        for m, r in entry["runs"].items():
            label, colour, _ = STYLE[m]
            ax.scatter(r["to_mixture"], r["to_barycenter"], s=14, color=colour, label=label)
            top = max(top, max(r["to_mixture"]), max(r["to_barycenter"]))
        ax.plot([0, top], [0, top], "--", color="0.6", lw=0.8)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("SW2² to the mixture")
        ax.set_ylabel("SW2² to the barycenter")
    axes[0].legend(fontsize=7)
    if figures_dir is not None:
        save_figure(fig, Path(figures_dir) / "targets.png")
    return fig
