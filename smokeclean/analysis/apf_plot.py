"""The APF evaluation's plot: force components over a session, raw against cleaned (the paper's
Figs. 6 and 7)."""

from __future__ import annotations

from pathlib import Path

from smokeclean.io.atomic import atomic_path


def write_force_plot(series, path: Path, preset: str, params: dict) -> Path:
    """Force components against time / scan index: raw (grey) against cleaned (blue) and the
    environment-only reference (green, dashed) when known; one column per sequence."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = len(series)
    fig, axes = plt.subplots(3, columns, figsize=(4 + 4 * columns, 7), sharex="col",
                             squeeze=False, constrained_layout=True)
    for c, s in enumerate(series):
        marker = "o" if len(s.scans) < 40 else None
        for i, axis in enumerate("xyz"):
            ax = axes[i][c]
            ax.plot(s.times, s.raw[:, i], color="0.45", marker=marker, ms=3, label="raw")
            ax.plot(s.times, s.clean[:, i], color="tab:blue", marker=marker, ms=3,
                    label=f"cleaned ({preset})")
            if s.reference is not None:
                ax.plot(s.times, s.reference[:, i], color="tab:green", ls="--",
                        label="environment only (ground truth)")
            ax.axhline(0, color="0.8", lw=0.8, zorder=0)
            ax.set_ylabel(f"F_{axis}")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"{s.name} ({s.frame} frame)")
                ax.legend(fontsize=8)
        axes[2][c].set_xlabel(s.time_label)
    fig.suptitle(f"APF repulsive force, {params['form']} form, r_F = {params['radius_m']:g} m, "
                 f"k = {params['gain']:g}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return Path(path)
