"""The figures: Figure 3 of the paper, the sensitivity forest plot, the targets scatter,
and two helpers the notebook's figures use (`break_at_wraps`, `parameter_label`).

Each plot function takes the JSON-ready dict that figure3.py or studies.py saved and
returns a matplotlib Figure; given a folder, it also writes the PNG there atomically. So a
figure is redrawn from `figures/*.json` without rerunning anything: `load_saved` reads one,
`redraw` redraws a folder's PNGs of these three from their JSON (regime.png is
regime.plot_regime's, from regime.json).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

from experiment import sweep

STYLE = {"smmotil": ("SMMOTIL", "C0", "-"), "scotil": ("SCOTIL", "C1", "-"),
         "true_reward_matched": ("DQN on true reward, matched scale", "k", "-"),
         "true_reward": ("DQN on true reward, scale 1 (extra)", "0.45", "--"),
         "constant": ("constant reward", "C2", ":"), "random": ("random policy", "C7", "-")}
"""Label, colour and line style of each run kind. Dotted lines are drawn thicker and on top,
so the constant reward stays visible where it equals another run kind (CartPole's true
reward is 1 per step, so there it is the matched true reward)."""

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
            ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2, lw=0)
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


def plot_sensitivity(study, figures_dir=None):
    """Forest plot: per panel, SMMOTIL − SCOTIL of the final score with its interval, one
    row per choice the panel has; filled red where the interval excludes 0, open blue where
    it does not. A panel names its rows when they differ from its left neighbour's.
    Writes ``sensitivity.png``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    n_rows = max(len(cells) for cells in study["cells"].values())
    fig = Figure(figsize=(3.2 * len(study["cells"]), 0.35 * n_rows + 1.8),
                 layout="constrained")
    axes = fig.subplots(1, len(study["cells"]), squeeze=False)[0]
    left = None
    for ax, (setting, cells) in zip(axes, study["cells"].items()):
        rows = [c for c in study["choices"] if c in cells]
        for row, c in enumerate(rows):
            t = cells[c]
            significant = t["ci_low"] > 0 or t["ci_high"] < 0
            colour = "C3" if significant else "C0"
            ax.errorbar(t["difference"], row, xerr=[[t["difference"] - t["ci_low"]],
                                                    [t["ci_high"] - t["difference"]]],
                        fmt="o", color=colour, mfc=colour if significant else "white", capsize=2)
        ax.set_yticks(range(len(rows)), rows if rows != left else [], fontsize=8)
        ax.set_ylim(len(rows) - 0.5, -0.5)                  # first choice on top
        left = rows
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(setting, fontsize=9)
        ax.set_xlabel("SMMOTIL − SCOTIL, final score")
    level = f"{100 * study['confidence']:.0f} % interval"
    fig.legend(handles=[Line2D([], [], color="C3", marker="o", label=f"{level} excludes 0"),
                        Line2D([], [], color="C0", marker="o", mfc="white",
                               label=f"{level} contains 0")],
               loc="outside lower center", ncols=2, fontsize=8)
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


def redraw(folder):
    """Redraw the PNGs of this module in `folder` (e.g. figures/) from the JSON saved there:
    figure3*.png from summary.json, sensitivity.png, targets.png (regime.png: regime.py's
    plot_regime); a JSON that is absent is skipped.
    Returns the names of the JSON files drawn."""
    plots = {"summary.json": (plot_figure3, "python reproduce.py"),
             "sensitivity.json": (plot_sensitivity, "python reproduce.py --sensitivity"),
             "targets.json": (plot_targets, "python reproduce.py --targets")}
    drawn = []
    for name, (plot, command) in plots.items():
        if (Path(folder) / name).exists():
            plot(load_saved(Path(folder) / name, command), folder)
            drawn.append(name)
    return drawn
