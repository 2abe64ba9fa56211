"""The experiment of the paper and its machinery: what `python reproduce.py` runs.

The method files stand at the repository's root (smmotil.py, envs.py, dqn_numpy.py); this
package composes them into the paper's experiment. Read it in this order:

    runs.py        one run: ExperimentConfig, a DQN on imitation rewards or a control
    figure3.py     Figure 3: every panel, method and seed, then the summary and the figure
    prepare.py     the set-up every study shares: one checked Sweep (seeds, episodes, pool,
                   folders, config) and the lock
    experts.py     the Table 1 experts: training, demonstrations, the cache in data/
    stats.py       bootstrap intervals, the verdicts, Holm's correction, the tables
    figures.py     every plot (Figure 3, the studies, the regime map), drawn from the saved JSON
    studies.py     the sensitivity study, the targets study, the animations
    regime.py      the regime map: SMMOTIL − SCOTIL as the mixture and barycenter move apart
    weights.py     geometry or weights: target (mixture, barycenter) × expert weights, and the
                   ideal expert trained on the agent's own dynamics
    animations.py  the GIF writer
    sweep.py       saved runs, digests, the pool, the lock, clean stops (knows nothing of the paper)
    benchmarks.py  speed beside Gymnasium, POT and PyTorch: `python -m experiment.benchmarks`

Nothing is re-exported here: import the module you need (`from experiment import runs`).
"""
