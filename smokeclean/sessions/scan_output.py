"""Writing one scan's output set in a batch run: its kept and removed points in the trees,
the pictures asked for and its report, the report last."""

from __future__ import annotations

from smokeclean.outputs.files import Pictures
from smokeclean.sessions.source import ScanRef, ScanSource, SessionOutput


def write_scan(source: ScanSource, ref: ScanRef, plan, result, sha256: str | None,
               out: SessionOutput, pictures: Pictures, extra: dict | None = None,
               made: dict | None = None) -> None:
    """Write the scan's set, its report last: ``result`` is its cleaning, ``sha256`` that of
    what was read, ``extra`` more report entries and ``made`` more made-from entries."""
    from smokeclean.outputs.files import write_set
    from smokeclean.outputs.report import scan_report
    from smokeclean.outputs.session_summary import intensity_sample

    made_from = {**plan.made_from, "input": {**plan.made_from["input"], "sha256": sha256},
                 **(made or {})}
    parts = source.scan_parts(ref, result, out)
    parts.update(pictures_of(ref, result, out, pictures))
    report = scan_report(result, ref.path or f"{source.root} scan {ref.index}", made_from,
                         {"velocity_from": plan.velocity_from,
                          "intensity_sample": intensity_sample(result),
                          **({} if plan.session_gate is None else
                             {"session_gate": plan.session_gate}), **(extra or {})})
    write_set({"report": out.report(ref), **{kind: path for kind, (path, _) in parts.items()}},
              {}, report, files={kind: write for kind, (_, write) in parts.items()})


def pictures_of(ref: ScanRef, result, out: SessionOutput, pictures: Pictures) -> dict:
    """The pictures (and the marked cloud, in the scan's format) asked for in the scan's set,
    beside its report: kind -> (path, writer)."""
    drawn = {}
    if pictures.marked:
        from smokeclean.io import EXTENSIONS
        from smokeclean.outputs.files import marked_writer

        ext, write = marked_writer(result, EXTENSIONS.get(
            ref.path.suffix.lower() if ref.path else "", "pcd"))
        drawn["marked"] = (out.reports / f"{ref.name}.marked.{ext}", write)
    if pictures.figure:
        from smokeclean.outputs.weibull_figure import write_weibull_figure

        drawn["weibull"] = (out.figure(ref), lambda path: write_weibull_figure(
            result, path, title=ref.name))
    if pictures.screenshot:
        from smokeclean.render import render_comparison
        from smokeclean.stages import STAGE_NAMES

        drawn["screenshot"] = (out.screenshot(ref), lambda path: render_comparison(
            result.cloud.positions, result.stage, STAGE_NAMES, path,
            zoom=not pictures.whole_view))
    return drawn
