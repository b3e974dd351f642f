"""The APF evaluation as text: the markdown summary and the JSON of every scan's forces."""

from __future__ import annotations

import json
import math

from smokeclean.tables import json_safe, markdown_table


def _fmt(value: float) -> str:
    if value is None or math.isnan(value):
        return "n/a"
    return f"{value:.4g}"


def apf_markdown(series, preset: str, params: dict) -> str:
    """Per sequence: mean and variance of each force component, raw, cleaned and reference."""
    lines = [f"APF repulsive force ({params['form']} form, r_F = {params['radius_m']:g} m, "
             f"k = {params['gain']:g}), raw vs cleaned with preset '{preset}'", ""]
    for s in series:
        summary = s.summary()
        within = summary["points_within_radius"]
        lines.append(f"## {s.name}: {len(s.scans)} scan{'s' if len(s.scans) != 1 else ''}, "
                     f"{s.frame} frame; points within r_F per scan: raw {within['raw']:.0f}, "
                     f"cleaned {within['clean']:.0f}"
                     + (f", environment-only {within['reference']:.0f}"
                        if "reference" in within else ""))
        lines.append("")
        header = ["component", "raw mean", "raw var", "clean mean", "clean var"]
        if s.reference is not None:
            header += ["ref mean", "ref var", "RMSE raw-ref", "RMSE clean-ref"]
        rows = []
        for axis in ("x", "y", "z", "norm"):
            row = [axis, _fmt(summary["raw"][axis]["mean"]), _fmt(summary["raw"][axis]["var"]),
                   _fmt(summary["clean"][axis]["mean"]), _fmt(summary["clean"][axis]["var"])]
            if s.reference is not None:
                row += [_fmt(summary["reference"][axis]["mean"]),
                        _fmt(summary["reference"][axis]["var"])]
                if axis == "norm":
                    row += [_fmt(summary["error_raw"]["mean_error_norm"]),
                            _fmt(summary["error_clean"]["mean_error_norm"])]
                else:
                    row += [_fmt(summary["error_raw"][f"rmse_{axis}"]),
                            _fmt(summary["error_clean"][f"rmse_{axis}"])]
            rows.append(row)
        lines.append(markdown_table(header, rows, [False] + [True] * (len(header) - 1)))
        if s.reference is not None:
            lines.append("")
            lines.append("norm row, last two columns: mean |F - F_ref| over scans.")
        lines.append("")
    return "\n".join(lines)


def apf_json(series, preset: str, params: dict) -> str:
    """Every scan's force vectors and point counts, with the summaries."""
    data = {"preset": preset, **params, "sequences": []}
    for s in series:
        entry = {"name": s.name, "frame": s.frame, "time_label": s.time_label,
                 "summary": s.summary(), "scans": []}
        for i, scan in enumerate(s.scans):
            item = {"scan": scan, "t": float(s.times[i]), "raw": s.raw[i].tolist(),
                    "clean": s.clean[i].tolist(), "raw_points": s.raw_points[i],
                    "clean_points": s.clean_points[i]}
            if s.reference is not None:
                item["reference"] = s.reference[i].tolist()
                item["reference_points"] = s.reference_points[i]
            entry["scans"].append(item)
        data["sequences"].append(entry)
    return json.dumps(json_safe(data), indent=2) + "\n"
