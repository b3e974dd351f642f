"""`smokeclean map`: clean an accumulated SLAM map in tiles, or build one from a cleaned session."""

from __future__ import annotations

from pathlib import Path

import click

from smokeclean.cli.common import (
    config_options,
    detail_line,
    guarded,
    info_line,
    progress,
    renamed_option,
    resolve_config,
    stage_lines,
    warning_line,
)
from smokeclean.errors import SmokecleanError
from smokeclean.workers import default_jobs

MAP_FORMATS = ("pcd", "ply", "las", "laz")


def _print_result(name: str, result, paths: dict) -> None:
    removed = int(result.smoke_mask.sum())
    by_stage = ", ".join(f"{k} {v}" for k, v in result.removed_by().items() if v) or "none"
    share = 100 * removed / len(result.cloud)
    info_line(f"{name}: {len(result.cloud)} points, removed {removed} ({share:.2f} %: "
              f"{by_stage}) in {result.tiles} tiles, {result.milliseconds / 1000:.1f} s -> "
              f"{paths['clean']}")
    for note in result.notes:
        info_line(f"{name}: {note}")
    stage_lines(result.stages)
    for stage, fitted in result.fitted.items():
        detail_line(f"  {stage} fitted once on the map: "
                    + ", ".join(f"{key} {value:.6g}" if isinstance(value, float) else
                                f"{key} {value}" for key, value in fitted.items()))
    for warning in result.warnings:
        warning_line(f"{name}: {warning}")


@click.command("map")
@click.argument("map_path", required=False, type=click.Path(path_type=Path), metavar="MAP")
@click.option("-o", "--out", "out_dir", type=click.Path(path_type=Path), default=Path("."),
              show_default=True, help="Output folder (created if missing).")
@click.option("--trajectory", "trajectory_path", type=click.Path(path_type=Path),
              help="Sensor trajectory: TUM, KITTI (DLO's kitti_traj.txt) or LIO-SAM's "
                   "transformations.pcd. Without it, the stages that need a sensor origin "
                   "are skipped.")
@click.option("--tile-size", "tile_size_m", type=click.FloatRange(1, 10000), default=50.0,
              show_default=True, help="Tile edge (m) in the XY plane.")
@click.option("-j", "--jobs", type=click.IntRange(1, 512), default=None,
              help="Worker processes for the tiles [default: all cores].")
@config_options
@click.option("--marked", is_flag=True,
              help="Also write <stem>.marked.<ext>: every point with a 'stage' field (LAS/LAZ: "
                   "removed points get Classification 7, low noise).")
@click.option("--output-format", "fmt", type=click.Choice(MAP_FORMATS), default=None,
              help="Output format [default: the map's own when it is one of these, else pcd].")
@renamed_option("--format", "--output-format", "fmt", type=click.Choice(MAP_FORMATS))
@click.option("--session", "session_dir", type=click.Path(path_type=Path),
              help="Build the map from a session cleaned by `smokeclean batch` "
                   "(OUTDIR/<session>) instead of cleaning MAP.")
@click.option("--voxel", "voxel_m", type=click.FloatRange(0, 100, min_open=True),
              help="With --session: keep the first point of each voxel of this size (m).")
@click.option("--carve", is_flag=True,
              help="With --session: also remove the map points that beams of other scans "
                   "passed through (transient: drifting smoke, dust drawn anew each frame); "
                   "options: --set carve.<option>=<value>.")
@click.option("--force", is_flag=True,
              help="With --session: build the map even when scans of the session failed "
                   "(without them).")
@guarded
def map_command(map_path, out_dir, trajectory_path, tile_size_m, jobs, preset, config_path,
                velocity_mps, intensity_field, sets, marked, fmt, session_dir, voxel_m, carve,
                force):
    """Clean an accumulated SLAM map (DLO's dlo_map.pcd, DLIO's dlio_map.pcd, LIO-SAM's
    GlobalMap.pcd, FAST-LIO's scans.pcd, any PCD/PLY/LAS/LAZ), or build the map of a cleaned
    session.

    Each map point's sensor origin is the nearest trajectory position, so the range split and
    the range-scaled tests work in the map. The map is cleaned in tiles with halos (the result
    equals an untiled run) on all cores. Writes <stem>.clean.<ext>, <stem>.smoke.<ext>,
    <stem>.weibull.png and <stem>.report.json (with --marked also <stem>.marked.<ext>).

    \b
    Examples:
      smokeclean map dlo_map.pcd --trajectory kitti_traj.txt -o cleaned/
      smokeclean map GlobalMap.pcd --trajectory transformations.pcd -o cleaned/ --marked
      smokeclean map survey.laz --trajectory poses_tum.txt -o cleaned/ --output-format laz --marked
      smokeclean map --session cleaned/run1 --voxel 0.1 -o maps/
      smokeclean map --session cleaned/run1 --voxel 0.1 --carve -o maps/
      smokeclean map --session cleaned/run1 --carve --set carve.min_free=3 -o maps/
    """
    _, config = resolve_config(preset, config_path, velocity_mps, sets, intensity_field)
    if session_dir is not None:
        if map_path is not None:
            raise SmokecleanError("give either MAP or --session, not both")
        return _session_map(session_dir, out_dir, voxel_m, fmt or "pcd", carve, marked,
                            config, force)
    if carve:
        raise SmokecleanError("--carve needs the scans and poses: use --session")
    if map_path is None:
        raise SmokecleanError("give the MAP to clean (or --session OUTDIR/<session>)")
    from smokeclean.io import load
    from smokeclean.io.atomic import check_folder_writable, remove_stale_temporaries
    from smokeclean.maps.clean import check_map, clean_map
    from smokeclean.maps.origins import check_trajectory_covers
    from smokeclean.outputs.files import check_outputs, check_partition_writable, write_map_outputs
    from smokeclean.trajectories import read_trajectory

    if voxel_m is not None:
        raise SmokecleanError("--voxel applies to --session maps only")
    ext = fmt or (map_path.suffix.lower().lstrip(".") if map_path.suffix.lower().lstrip(".")
                  in MAP_FORMATS else "pcd")
    check_outputs([map_path], out_dir, [trajectory_path] if trajectory_path else [],
                  ext_of=lambda path: ext)
    check_folder_writable(out_dir)
    trajectory = read_trajectory(trajectory_path) if trajectory_path is not None else None
    cloud = load(map_path)
    check_map(cloud, config, str(map_path))
    check_partition_writable(cloud, map_path, out_dir, ext=ext, marked=marked)
    positions = None
    trajectory_info = None
    if trajectory is not None:
        positions = trajectory.positions_m
        check_trajectory_covers(cloud, positions, str(trajectory_path))
        trajectory_info = {"path": str(trajectory_path), "poses": len(trajectory)}
    remove_stale_temporaries(out_dir)
    with progress(range(1), unit=" tiles", total=None) as bar:
        result = clean_map(cloud, config, positions, tile_size_m=tile_size_m,
                           jobs=jobs or default_jobs(), advance=bar.update)
    paths = write_map_outputs(result, map_path, out_dir, ext=ext, marked=marked,
                              trajectory=trajectory_info)
    _print_result(map_path.name, result, paths)


def _session_map(session_dir: Path, out_dir: Path, voxel_m: float | None, ext: str,
                 carve: bool, marked: bool, config, force: bool) -> None:
    from smokeclean.io import check_writable, save
    from smokeclean.io.atomic import check_folder_writable, remove_stale_temporaries
    from smokeclean.maps.accumulate import accumulate, session_scans
    from smokeclean.outputs.files import output_paths
    from smokeclean.outputs.overlap import check_apart

    name = Path(session_dir).name
    scans = session_scans(session_dir, force)
    if scans.left_out:
        warning_line(f"{session_dir}: the map leaves out the {len(scans.left_out)} scans that "
                     f"failed: {', '.join(scans.left_out)}")
    target = out_dir / f"{name}.map.{ext}"
    outputs = [target, *output_paths(target, out_dir, True, ext=ext).values()]
    check_apart(scans.inputs, output_files=[("output", path) for path in outputs])
    check_folder_writable(out_dir)
    cloud = accumulate(scans, voxel_m)
    kind = "cleaned" if scans.cleaned else "raw"
    if not carve:
        check_writable(cloud, target)
        remove_stale_temporaries(out_dir)
        save(cloud, target)
        info_line(f"{name}: {len(scans.refs)} {kind} scans -> {len(cloud)} map points -> "
                  f"{target}")
        return
    from smokeclean.maps.carve import carve_map
    from smokeclean.outputs.files import check_partition_writable, write_carve_outputs

    check_partition_writable(cloud, Path(f"{name}.map.{ext}"), out_dir, ext=ext, marked=marked)
    remove_stale_temporaries(out_dir)
    result = carve_map(cloud, scans.returns, scans.poses, config.carve)
    paths = write_carve_outputs(result, Path(f"{name}.map.{ext}"), out_dir, ext=ext,
                                marked=marked, source=str(session_dir))
    removed = int(result.smoke_mask.sum())
    info_line(f"{name}: {len(scans.refs)} {kind} scans -> {len(cloud)} map points, carved "
              f"{removed} ({100 * removed / max(len(cloud), 1):.2f} %) in "
              f"{result.milliseconds / 1000:.1f} s -> {paths['clean']}")
    for warning in result.warnings:
        warning_line(f"{name}: {warning}")


COMMANDS = [map_command]
