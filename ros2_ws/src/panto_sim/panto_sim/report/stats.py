"""Contact-force statistics of recorded runs and the comparison of the paper's eq. (93).

ROS-free.  For a force history F (one sample per integration step, k = 0..N):

* mean mu, standard deviation lambda (population, ``ddof=0``), min, max, mu - 3 lambda,
  mu + 3 lambda, and the share of samples with F >= 0 (contact preload lost);
* with an uncontrolled baseline u and a controlled run c, eq. (93) in percent
  (:mod:`panto_sim.report.paper`, which also holds the paper's Table 2 and states the sign
  convention of mu_F).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from panto_sim.report.paper import PAPER_TABLE2, mean_change, std_reduction



@dataclass
class ForceStats:
    """Contact-force statistics of one run [N]; ``share_nonnegative`` in [0, 1]."""

    samples: int
    mean: float
    std: float
    min: float
    max: float
    lower_3sigma: float
    upper_3sigma: float
    share_nonnegative: float


def force_stats(force) -> ForceStats:
    """Statistics of a force history (population standard deviation)."""
    force = np.asarray(force, dtype=float)
    if force.size == 0:
        raise ValueError('no contact-force samples')
    mean = float(force.mean())
    std = float(force.std())
    return ForceStats(samples=int(force.size), mean=mean, std=std, min=float(force.min()),
                      max=float(force.max()), lower_3sigma=mean - 3 * std,
                      upper_3sigma=mean + 3 * std,
                      share_nonnegative=float(np.count_nonzero(force >= 0.0)) / force.size)


def compare(baseline: ForceStats, controlled: ForceStats) -> dict:
    """Eq. (93) in percent: mu_F and lambda_F (:mod:`panto_sim.report.paper`)."""
    return {'mu_F': 100.0 * mean_change(baseline.mean, controlled.mean),
            'lambda_F': 100.0 * std_reduction(baseline.std, controlled.std)}


def format_stats(label: str, stats: ForceStats) -> list:
    """Lines describing one run's statistics."""
    return [f'{label}: {stats.samples} samples',
            f'  mean F            {stats.mean:10.3f} N',
            f'  std F (pop.)      {stats.std:10.3f} N',
            f'  min / max F       {stats.min:10.3f} N / {stats.max:.3f} N',
            f'  mean -/+ 3 sigma  {stats.lower_3sigma:10.3f} N / {stats.upper_3sigma:.3f} N',
            f'  share F >= 0      {100 * stats.share_nonnegative:10.3f} %']


def format_comparison(baseline: ForceStats, controlled: ForceStats) -> list:
    """Table of ours next to the paper's Table 2."""
    change = compare(baseline, controlled)
    paper = PAPER_TABLE2
    rows = [('uncontrolled mean F [N]', baseline.mean, paper['uncontrolled_mean']),
            ('uncontrolled std F [N]', baseline.std, paper['uncontrolled_std']),
            ('controlled mean F [N]', controlled.mean, paper['controlled_mean']),
            ('controlled std F [N]', controlled.std, paper['controlled_std']),
            ('mu_F eq. (93) [%]', change['mu_F'], paper['mu_F']),
            ('lambda_F eq. (93) [%]', change['lambda_F'], paper['lambda_F'])]
    lines = [f'{"":26s}{"ours":>12s}{"paper":>12s}']
    lines += [f'{name:26s}{ours:12.3f}{theirs:12.3f}' for name, ours, theirs in rows]
    return lines


def write_plots(path_stem: str, runs: list) -> list:
    """PNG plots of F(t) and its histogram for (label, t, F) runs; returns the paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(10, 4))
    for label, t, force in runs:
        ax.plot(t, force, label=label, linewidth=0.8)
    ax.axhline(0.0, color='k', linewidth=0.5)
    ax.set_xlabel('simulation time t [s]')
    ax.set_ylabel('contact force F [N]')
    ax.set_title('Pantograph/catenary contact force')
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    paths.append(f'{path_stem}_force.png')
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, _, force in runs:
        ax.hist(force, bins=60, alpha=0.6, label=label)
    ax.set_xlabel('contact force F [N]')
    ax.set_ylabel('samples')
    ax.set_title('Contact-force distribution')
    ax.legend()
    fig.tight_layout()
    paths.append(f'{path_stem}_histogram.png')
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def plot_stem(run_path: str, baseline_path: str | None = None) -> str:
    """Path prefix of the plots, next to the run file."""
    stem = os.path.splitext(run_path)[0]
    if baseline_path:
        stem += '_vs_' + os.path.splitext(os.path.basename(baseline_path))[0]
    return stem + '_report'
