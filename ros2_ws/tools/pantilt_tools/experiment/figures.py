"""Figures in the manner of the paper's Figs. 5–8 (matplotlib, Agg backend: no display needed).

Figs. 5–7: pointing error per axis over the run, with the instant control turns on; Fig. 8: the ASC's
estimates m̂ and d̂ per axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from pantilt_tools.experiment.metrics import AXIS_NAMES, Record


def _error_panel(ax, record: Record, k: int, title: str) -> None:
    ax.plot(
        record.t, np.degrees(record.true_error[:, k]), lw=0.7, color='tab:blue', label='true (ground truth)'
    )
    ax.plot(
        record.frame_t,
        np.degrees(record.measured[:, k]),
        '.',
        ms=1.5,
        color='tab:orange',
        label='measured (vision)',
    )
    ax.axvline(record.control_on_s, color='k', ls='--', lw=0.8)
    ax.text(record.control_on_s, 1.0, ' control on', transform=ax.get_xaxis_transform(), va='top', fontsize=7)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel('time (s)', fontsize=8)
    ax.set_ylabel('pointing error (deg)', fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def pointing_error_figure(
    panels: Sequence[tuple[str, Record, int]], path: str | Path, title: str = ''
) -> Path:
    """A grid of pointing-error panels (Figs. 5–7).

    Args:
        panels: per panel its title, the run's record and the axis index (0 yaw, 1 pitch); up to four
            panels make a 2×2 grid, in the paper's order (a) (b) (c) (d).
        path: PNG to write.
        title: figure title.

    Returns:
        The path written.
    """
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 2.8 * rows), squeeze=False)
    for i, (panel_title, record, k) in enumerate(panels):
        _error_panel(axes[i // cols][i % cols], record, k, f'({chr(97 + i)}) {panel_title}')
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis('off')
    axes[0][0].legend(fontsize=7, loc='lower left')
    return _save(fig, path, title)


def estimates_figure(record: Record, path: str | Path, title: str = '') -> Path:
    """The ASC's estimates m̂_1, m̂_2, d̂_1, d̂_2 over time (Fig. 8).

    Args:
        record: a run with ``m_hat`` and ``d_hat`` estimates.
        path: PNG to write.
        title: figure title.

    Returns:
        The path written.
    """
    fig, axes = plt.subplots(2, 2, figsize=(10.4, 5.6), squeeze=False)
    labels = {'m_hat': ('m̂', '1/(kg·m²)'), 'd_hat': ('d̂', 'rad/s²')}
    letter = iter('abcd')
    for row, name in enumerate(('m_hat', 'd_hat')):
        values = record.estimates.get(name)
        for k in range(2):
            ax = axes[row][k]
            symbol, unit = labels[name]
            ax.set_title(f'({next(letter)}) estimate of {symbol[0]}{k + 1} ({AXIS_NAMES[k]})', fontsize=9)
            if values is not None and len(values):
                ax.plot(record.estimate_t, values[:, k], lw=0.8)
            ax.axvline(record.control_on_s, color='k', ls='--', lw=0.8)
            ax.set_xlabel('time (s)', fontsize=8)
            ax.set_ylabel(f'{symbol}{k + 1} ({unit})', fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    return _save(fig, path, title)


def run_figure(record: Record, path: str | Path, title: str = '') -> Path:
    """One run: pointing error per axis, plus the estimates m̂ and d̂ when the controller has them."""
    has_estimates = all(name in record.estimates for name in ('m_hat', 'd_hat'))
    rows = 3 if has_estimates else 1
    fig, axes = plt.subplots(rows, 2, figsize=(10.4, 2.8 * rows), squeeze=False)
    for k in range(2):
        _error_panel(axes[0][k], record, k, AXIS_NAMES[k])
    axes[0][0].legend(fontsize=7, loc='lower left')
    if has_estimates:
        for row, name in ((1, 'm_hat'), (2, 'd_hat')):
            for k in range(2):
                ax = axes[row][k]
                ax.plot(record.estimate_t, record.estimates[name][:, k], lw=0.8)
                ax.axvline(record.control_on_s, color='k', ls='--', lw=0.8)
                ax.set_title(f'{name} ({AXIS_NAMES[k]})', fontsize=9)
                ax.set_xlabel('time (s)', fontsize=8)
                ax.tick_params(labelsize=7)
                ax.grid(alpha=0.3)
    return _save(fig, path, title)


def _save(fig: plt.Figure, path: str | Path, title: str) -> Path:
    """Title, lay out and write ``fig`` to ``path`` (PNG, folders made as needed), then close it."""
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
