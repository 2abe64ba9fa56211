"""GIF animations of recorded Pendulum and CartPole episodes, drawn by the envs themselves.

Each panel is drawn by ``envs.Pendulum.draw`` or ``envs.CartPole.draw``, the drawing that
``env.render()`` returns as a frame, so an animation and a rendered frame show the same
system. Written with matplotlib's animation module and its Pillow writer (Pillow comes with
matplotlib). Test: ``pytest tests/test_animations.py``.
"""

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

import envs
from experiment import sweep


def animate(trajectories, env_name, lengths, titles, path, fps=20, stride=2):
    """Write a GIF of recorded observations side by side, one panel per trajectory. A
    trajectory that ends early holds its last state, marked "ended"; all panels share the
    widest panel's view, so lengths compare.

    Parameters
    ----------
    trajectories : list of array (T_i, obs_dim), T_i >= 1 -- observations of ``env_name``.
    env_name : "Pendulum" or "CartPole".
    lengths : list of float -- each panel's ``length`` parameter (CartPole: HALF the pole).
    titles : list of str -- one per panel.
    path : path-like -- the .gif to write; written to a temporary file, then moved in place.
    fps : int >= 1 -- frames per second.
    stride : int >= 1 -- every ``stride``-th observation is a frame.

    Returns
    -------
    n_frames : int -- max_i ceil(T_i / stride).

    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "swing.gif"
    >>> animate([np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 3.0]])], "Pendulum", [1.0], ["l = 1"],
    ...         path, stride=1), path.exists()
    (2, True)
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.figure import Figure

    if env_name not in ("Pendulum", "CartPole"):
        raise ValueError(f"env_name must be 'Pendulum' or 'CartPole', got {env_name!r}")
    if not (len(trajectories) == len(lengths) == len(titles) >= 1):
        raise ValueError(f"trajectories, lengths and titles must have one entry per panel, "
                         f"got {len(trajectories)}, {len(lengths)}, {len(titles)}")
    systems = [envs.make(env_name, length=length) for length in lengths]
    trajectories = [np.asarray(t, dtype=float) for t in trajectories]
    for i, traj in enumerate(trajectories):
        if traj.ndim != 2 or traj.shape[0] < 1 or traj.shape[1] != systems[i].obs_dim:
            raise ValueError(f"trajectories[{i}] must have shape (T, {systems[i].obs_dim}) "
                             f"with T >= 1, got shape {traj.shape}")
    fps = sweep.check_int("fps", fps, 1)
    stride = sweep.check_int("stride", stride, 1)
    n_frames = max(-(-len(traj) // stride) for traj in trajectories)   # ceil(T / stride)

    fig = Figure(figsize=(1.9 * len(systems), 2.1), dpi=60, layout="constrained")
    axes = fig.subplots(1, len(systems), squeeze=False)[0]
    poses = [system.draw(ax) for system, ax in zip(systems, axes)]
    xlim = min(ax.get_xlim()[0] for ax in axes), max(ax.get_xlim()[1] for ax in axes)
    ylim = min(ax.get_ylim()[0] for ax in axes), max(ax.get_ylim()[1] for ax in axes)
    texts = []
    for ax, title in zip(axes, titles):
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_title(title, fontsize=7)
        texts.append(ax.text(0.03, 0.03, "", transform=ax.transAxes, fontsize=6))

    def frame(i):
        artists = []
        for traj, pose, text in zip(trajectories, poses, texts):
            t = min(i * stride, len(traj) - 1)
            artists.extend(pose(traj[t]))
            text.set_text(f"step {t + 1}" + (" (ended)" if i * stride >= len(traj) else ""))
        return artists + texts

    anim = FuncAnimation(fig, frame, frames=n_frames, blit=False)
    path = Path(path)
    # written whole under a name only this code makes (the writer needs one ending in .gif),
    # then renamed; a killed run's is removed by the next sweep's lock, as sweep.py's are
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                   suffix=sweep.TMP_SUFFIX + ".gif")
        os.close(fd)
        try:
            anim.save(tmp, writer=PillowWriter(fps=fps))
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(OSError):           # renamed, or its folder is gone
                os.unlink(tmp)
    except OSError as err:
        raise sweep.SaveFailed(path, err) from None
    return n_frames
