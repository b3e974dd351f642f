"""``smokeclean sim``: simulate labelled LiDAR scans and sessions with smoke, dust and snow."""

from __future__ import annotations

import time
from pathlib import Path

import click

from smokeclean.cli.common import (
    guarded,
    info_line,
    intensity_column,
    intensity_field_option,
    renamed_option,
    result_text,
    warning_line,
)

SENSOR_NAMES = ("vlp16", "hdl32", "vlp32c", "os1-64", "os0-128")
MAP_KINDS = ("pcl", "dlo", "dlio", "liosam", "fastlio", "first")
SCENE_NAMES = ("tunnel", "junction", "yard", "road")
INTENSITY_MODEL_NAMES = ("velodyne", "ouster", "legacy")
AEROSOL_HELP = ("none, or a '+'-joined list of smoke, haze, dust, snow (e.g. smoke+dust); "
                "haze only in tunnel and junction, snow only in yard and road")


def _aerosol(ctx, param, value: str) -> str:
    from smokeclean.errors import ConfigError
    from smokeclean.sim.aerosol import parse_aerosol

    try:
        kinds = parse_aerosol(value)
    except ConfigError as error:
        raise click.BadParameter(str(error)) from None
    return "+".join(kinds) or "none"


def _common(command):
    command = click.option(
        "--intensity-model", type=click.Choice(INTENSITY_MODEL_NAMES), default=None,
        help="What the sensor reports: velodyne (calibrated counts 0-255), ouster (photon "
             "signal 0-65535) or legacy (the earlier continuous model). "
             "[default: the sensor's own: ouster for os1-64 and os0-128, else velodyne]")(command)
    command = click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
                           help="Random seed; the same seed gives identical output.")(command)
    command = click.option("--aerosol", default="smoke", show_default=True, callback=_aerosol,
                           help=AEROSOL_HELP)(command)
    command = click.option("--scene", type=click.Choice(SCENE_NAMES), default="tunnel",
                           show_default=True)(command)
    return command


def _drive(frames_default: int):
    """The options of a simulated drive: --sensor, those of :func:`_common`, --frames, --speed,
    --rate, --overwrite (of the output folder) and the movers and dark objects."""
    def decorate(command):
        command = click.option("--dark-objects", is_flag=True,
                               help="Dark rubber near the start: two tyres, a mat and a hose "
                                    "(0.03-0.035).")(command)
        command = click.option("--vehicles", type=click.IntRange(0, 10), default=0,
                               show_default=True, help="Vehicles driving through the scene "
                               "(source moving_vehicle, label 2).")(command)
        command = click.option("--walkers", type=click.IntRange(0, 10), default=0,
                               show_default=True, help="People walking through the scene "
                               "(source walker, label 2).")(command)
        command = click.option("--overwrite", is_flag=True,
                               help="Write into a folder that is not empty.")(command)
        command = click.option("--rate", type=click.FloatRange(0, 100, min_open=True),
                               default=10.0, show_default=True, help="Scan rate, Hz.")(command)
        command = click.option("--speed", type=click.FloatRange(0, 20), default=1.2,
                               show_default=True, help="Robot speed along the route, m/s.")(
            command)
        command = click.option("--frames", type=click.IntRange(min=1), default=frames_default,
                               show_default=True)(command)
        command = _common(command)
        return click.option("--sensor", type=click.Choice(SENSOR_NAMES), default="vlp16",
                            show_default=True)(command)
    return decorate


def _out(help_text: str, kind: str):
    """``-o/--out`` (required): a ``file`` or ``folder``; ``--output`` kept as a renamed alias."""
    path = click.Path(path_type=Path, **({"dir_okay": False} if kind == "file" else
                                         {"file_okay": False}))

    def decorate(command):
        command = renamed_option("--output", "--out", "output", required=True, type=path)(command)
        return click.option("-o", "--out", "output", type=path, help=help_text)(command)
    return decorate


def _share(clouds) -> float:
    import numpy as np

    labels = np.concatenate([c.fields["label"] for c in clouds])
    return float(np.mean(labels == 1)) if len(labels) else 0.0


@click.group("sim")
def sim() -> None:
    """Simulate labelled LiDAR data: mine drifts with smoke, haze or dust, an open yard with
    dust, a road in falling snow.

    Every point carries ground truth: label (0 environment, 1 aerosol, 2 small object) and
    source (which surface or aerosol); see docs/simulation.md.
    """


@sim.command("scan")
@click.option("--sensor", type=click.Choice(SENSOR_NAMES), default="os1-64", show_default=True)
@_common
@_out("Output file (.pcd, .ply or .bin). [required]", "file")
@guarded
def scan(sensor: str, scene: str, aerosol: str, seed: int, intensity_model: str | None,
         output: Path) -> None:
    """Simulate one scan, in the sensor frame, and write it.

    \b
    Examples:
      smokeclean sim scan --sensor os1-64 --scene tunnel --aerosol smoke -o scan.pcd
      smokeclean sim scan --sensor vlp16 --aerosol smoke+dust --seed 3 -o dusty.pcd
      smokeclean sim scan --sensor vlp32c --scene road --aerosol snow -o snow.pcd
      smokeclean sim scan --scene yard --aerosol dust --intensity-model velodyne -o yard.pcd
    """
    import smokeclean
    from smokeclean.sim import simulate_scan

    start = time.perf_counter()
    cloud = simulate_scan(sensor, scene, aerosol, seed=seed, intensity_model=intensity_model)
    smokeclean.save(cloud, output)
    seconds = time.perf_counter() - start
    info_line(f"{output}: {len(cloud)} points, {100 * _share([cloud]):.1f} % aerosol, "
               f"{seconds:.2f} s")


@sim.command("session")
@_drive(10)
@_out("Session folder: scans/000000.pcd ..., poses.txt (TUM), map.pcd. [required]", "folder")
@guarded
def session(sensor: str, scene: str, aerosol: str, seed: int, intensity_model: str | None,
            frames: int, speed: float, rate: float, output: Path, overwrite: bool,
            walkers: int, vehicles: int, dark_objects: bool) -> None:
    """Simulate a robot driving along the scene's route and write the session folder.

    \b
    Examples:
      smokeclean sim session --sensor vlp16 --scene tunnel --aerosol dust --frames 20 -o run1/
      smokeclean sim session --aerosol smoke+haze --speed 0.8 --seed 2 -o run2/ --overwrite
      smokeclean sim session --sensor vlp32c --scene road --aerosol snow --speed 5 -o run3/
      smokeclean sim session --scene junction --aerosol smoke+dust --walkers 3 --dark-objects \\
          --frames 30 -o run4/
    """
    from smokeclean.sim import simulate_session, write_session
    from smokeclean.sim.session import check_session_folder

    check_session_folder(output, overwrite)
    start = time.perf_counter()
    result = simulate_session(sensor, scene, aerosol, frames=frames, speed_mps=speed,
                              rate_hz=rate, seed=seed, intensity_model=intensity_model,
                              walkers=walkers, vehicles=vehicles, dark_objects=dark_objects)
    write_session(result, output, overwrite=overwrite)
    seconds = time.perf_counter() - start
    points = sum(len(c) for c in result.scans)
    info_line(f"{output}: {frames} scans, {points} points, {100 * _share(result.scans):.1f} % "
               f"aerosol, map {len(result.map)} points, {seconds:.2f} s")


@sim.command("map")
@click.option("--kind", type=click.Choice(MAP_KINDS), required=True,
              help="Whose map: pcl (PCL VoxelGrid of every scan), dlo, dlio, liosam, fastlio, "
                   "first (first point per voxel, as map --session --voxel).")
@click.option("--leaf", "leaf_m", type=float, default=None,
              help="Leaf (m): the VoxelGrid leaf (pcl, first), save_pcd's leaf (dlo, dlio), "
                   "the surface leaf (liosam; edges half of it); fastlio takes none. "
                   "[default: pcl 0.1, dlo 0.25, dlio 0.25, liosam 0.4, first 0.1]")
@_drive(40)
@_out("Folder for the map and the files its system writes beside it. [required]", "folder")
@guarded
def map_command(kind: str, leaf_m: float | None, sensor: str, scene: str, aerosol: str,
                seed: int, intensity_model: str | None, frames: int, speed: float, rate: float,
                output: Path, overwrite: bool, walkers: int, vehicles: int,
                dark_objects: bool) -> None:
    """Simulate a session and save its map as a SLAM system saves it, labelled.

    Writes the system's files (dlo: dlo_map.pcd, kitti_traj.txt; dlio: dlio_map.pcd,
    poses_tum.txt; liosam: GlobalMap.pcd, CornerMap.pcd, SurfMap.pcd, trajectory.pcd,
    transformations.pcd; fastlio: scans.pcd, poses_tum.txt; pcl and first: map.pcd, poses.txt)
    and simulation.json. Every map point has a label field (0 environment, 1 aerosol,
    2 small object) and a source field: the majority of the returns that made it.

    \b
    Examples:
      smokeclean sim map --kind dlo --leaf 0.25 --sensor vlp16 --aerosol smoke+dust -o dlo/
      smokeclean map dlo/dlo_map.pcd --trajectory dlo/kitti_traj.txt -o cleaned/
      smokeclean sim map --kind liosam --sensor os1-64 --scene junction --aerosol dust -o ls/
      smokeclean sim map --kind pcl --leaf 0.05 --scene yard --aerosol dust --speed 3 -o pcl/
      smokeclean sim map --kind fastlio --scene junction --aerosol smoke --walkers 2 -o fl/
    """
    from smokeclean.errors import ConfigError
    from smokeclean.sim import simulate_session
    from smokeclean.sim.maps import build_map, check_leaf, summary, write_map
    from smokeclean.sim.session import check_session_folder

    try:
        leaf_m = check_leaf(kind, leaf_m)
    except ConfigError as error:
        raise click.BadParameter(str(error), param_hint="'--leaf'") from None
    check_session_folder(output, overwrite)
    start = time.perf_counter()
    session = simulate_session(sensor, scene, aerosol, frames=frames, speed_mps=speed,
                               rate_hz=rate, seed=seed, intensity_model=intensity_model,
                               walkers=walkers, vehicles=vehicles, dark_objects=dark_objects)
    slam_map = build_map(session, kind, leaf_m)
    about = {"sensor": sensor, "scene": scene, "aerosol": aerosol, "seed": seed,
             "intensity_model": intensity_model, "frames": frames, "speed_mps": speed,
             "rate_hz": rate, "walkers": walkers, "vehicles": vehicles,
             "dark_objects": dark_objects}
    write_map(slam_map, output, about)
    facts = summary(slam_map)
    info_line(f"{output / slam_map.map_file}: {facts['points']} points, "
               f"{100 * facts['aerosol_share']:.1f} % aerosol, {len(slam_map.keyframes)} of "
               f"{frames} scans, trajectory {output / slam_map.trajectory_file}, "
               f"{time.perf_counter() - start:.2f} s")
    for note in slam_map.notes:
        warning_line(note)


@sim.command("stats")
@click.argument("clouds", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--pool", is_flag=True, help="One column for all inputs together.")
@intensity_field_option
@guarded
def stats(clouds: tuple[Path, ...], pool: bool, intensity_field: str | None) -> None:
    """Print the intensity and range statistics of labelled clouds (real or simulated), the
    figures the simulator's intensity models are matched to (label 1 aerosol, else
    environment); the intensity is the field cleaning reads (--intensity-field: another).

    \b
    Examples:
      smokeclean sim stats ../shared/data/real-dust/*.pcd --pool
      smokeclean sim stats data/hdl32_yard_dust.pcd data/vlp32c_road_snow.pcd
    """
    from smokeclean.io import load
    from smokeclean.sim.stats import cloud_stats, stats_table

    loaded = [load(path) for path in clouds]
    fields = [intensity_column(cloud, intensity_field, str(path))[0]
              for path, cloud in zip(clouds, loaded)]
    if pool:
        rows = [(f"{len(loaded)} pooled", cloud_stats(loaded, fields))]
    else:
        rows = [(path.stem, cloud_stats([cloud], [field]))
                for path, cloud, field in zip(clouds, loaded, fields)]
    result_text(stats_table(rows))


COMMANDS = [sim]
