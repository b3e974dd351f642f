"""The Weibull figure (the paper's Fig. 2, second row): the intensities the intensity stage saw
with the fitted pdf and I_th, and beside it the whole cloud's kept and removed intensities."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smokeclean.filters.intensity import WeibullFit
from smokeclean.filters.intensity_gate import range_compensated
from smokeclean.io.atomic import atomic_path
from smokeclean.pipeline import Result


def write_weibull_figure(result: Result, path: str | Path, title: str = "") -> Path:
    """The figure of one run (see :func:`write_intensity_figure`)."""
    cloud = result.cloud
    intensity = cloud.column("intensity").astype(np.float64) if cloud.has("intensity") else None
    stage = result.threshold_stage()
    details = stage.details if stage is not None else None
    label = "intensity"
    if intensity is not None and getattr(details, "range_compensated", False):
        # the stage worked on I r^2 (a photon signal made range-free): plot what it saw
        intensity = range_compensated(intensity, np.linalg.norm(cloud.positions, axis=1))
        label = "intensity x r^2 (range-compensated)"
    saw_points = stage is not None and len(stage.candidates) and intensity is not None
    sample = intensity[stage.candidates] if saw_points else intensity
    return write_intensity_figure(path, sample, intensity, result.smoke_mask,
                                  fit=getattr(details, "fit", None),
                                  threshold=getattr(details, "threshold", None),
                                  mode_edge=getattr(details, "lowest_mode_upper", None),
                                  title=title, xlabel=label)


def write_intensity_figure(path: str | Path, sample: np.ndarray | None,
                           intensity: np.ndarray | None, removed: np.ndarray, *,
                           fit: WeibullFit | None = None, threshold: float | None = None,
                           mode_edge: float | None = None, title: str = "",
                           xlabel: str = "intensity") -> Path:
    """Left: histogram of ``sample`` (the fitted intensities) with the pdf of ``fit`` scaled to
    counts, I_th and the lowest mode's edge. Right: ``intensity`` split by ``removed``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    if sample is None or len(sample) == 0 or intensity is None:
        for ax in axes:
            ax.text(0.5, 0.5, "no intensity field", ha="center", va="center")
            ax.set_axis_off()
    else:
        finite = sample[np.isfinite(sample)]
        top = float(np.percentile(finite, 99.5)) if len(finite) else 1.0
        low = float(finite.min()) if len(finite) else 0.0
        edges = np.linspace(low, max(top, low + 1e-9), 81)
        axes[0].hist(finite, bins=edges, color="0.6", label=f"intensities ({len(finite)})")
        if fit is not None:
            x = np.linspace(edges[0], edges[-1], 400)
            # pdf scaled to counts: the fitted population times the bin width
            axes[0].plot(x, fit.pdf(x) * fit.n * (edges[1] - edges[0]), "b-",
                         label=f"Weibull α={fit.scale:.3g} γ={fit.shape:.3g} μ={fit.location:.3g}")
        if threshold is not None:
            axes[0].axvline(threshold, color="r", ls="--", label=f"I_th = {threshold:.4g}")
        if mode_edge is not None:
            axes[0].axvline(mode_edge, color="b", ls=":",
                            label=f"lowest mode ends at {mode_edge:.4g}")
        axes[0].set_title("fit (Eqs. 3, 4b)" if fit is not None else "no Weibull fit")
        axes[0].set_xlabel(xlabel)
        axes[0].set_ylabel("points")
        axes[0].legend(fontsize=8)
        finite_all = np.isfinite(intensity)
        whole, mask = intensity[finite_all], np.asarray(removed)[finite_all]
        axes[1].hist([whole[~mask], whole[mask]], bins=edges, color=["0.2", "red"],
                     label=[f"kept ({int((~mask).sum())})", f"removed ({int(mask.sum())})"],
                     histtype="stepfilled", alpha=0.6)
        axes[1].set_title("after filtering, whole cloud")
        axes[1].set_xlabel(xlabel)
        axes[1].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return Path(path)
