"""Regenerate the bundled samples: data/ and the demo scan in smokeclean/data/.

    python scripts/make_sample_data.py            # from the repository root

Every file is a labelled binary PCD written by the simulator (smokeclean.sim) with a fixed seed
and the sensor's own intensity model (velodyne counts for vlp16, hdl32 and vlp32c, ouster photon
signal for os1-64 and os0-128), so rerunning gives the same files, byte for byte.
"""

from __future__ import annotations

import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import smokeclean
from smokeclean.sim import SENSORS, simulate_scan, simulate_session, write_session

ROOT = Path(__file__).resolve().parents[1]

# To keep data/ small, the OS0-128 scan uses the sensor's 512-column mode and the session a
# VLP-16 spinning at 20 Hz (900 columns); both are modes the real sensors have.
OS0_512 = replace(SENSORS["os0-128"], columns=512)
VLP16_20HZ = replace(SENSORS["vlp16"], columns=900, rate_hz=20.0)

SCANS = [  # (sensor, scene, aerosol, seed, file name)
    ("os1-64", "tunnel", "smoke", 11, "os1-64_tunnel_smoke.pcd"),
    ("vlp16", "junction", "dust", 12, "vlp16_junction_dust.pcd"),
    (OS0_512, "tunnel", "haze", 13, "os0-128_tunnel_haze.pcd"),
    ("hdl32", "yard", "dust", 15, "hdl32_yard_dust.pcd"),
    ("vlp32c", "road", "snow", 16, "vlp32c_road_snow.pcd"),
]
SESSION = (VLP16_20HZ, "tunnel", "smoke", 10, 14, "session_vlp16_tunnel_smoke")
# The demo: dust thrown up around a vehicle in an open yard, as the real mine-dust frames show it.
DEMO = ("hdl32", "yard", "dust", 7, "demo_hdl32_yard_dust.pcd")


def _summary(path: Path, clouds) -> str:
    labels = np.concatenate([c.fields["label"] for c in clouds])
    return (f"{path.relative_to(ROOT)}: {len(labels)} points, "
            f"{100 * np.mean(labels == 1):.1f} % aerosol")


def main() -> int:
    data = ROOT / "data"
    data.mkdir(exist_ok=True)
    for sensor, scene, aerosol, seed, name in SCANS:
        start = time.perf_counter()
        cloud = simulate_scan(sensor, scene, aerosol, seed=seed)
        smokeclean.save(cloud, data / name)
        print(f"{_summary(data / name, [cloud])}, {time.perf_counter() - start:.1f} s")
    sensor, scene, aerosol, frames, seed, name = SESSION
    folder = data / name
    if folder.exists():
        shutil.rmtree(folder)
    session = simulate_session(sensor, scene, aerosol, frames=frames, rate_hz=sensor.rate_hz,
                               seed=seed)
    write_session(session, folder)
    print(f"{_summary(folder, session.scans)} in {frames} scans, map {len(session.map)} points")
    sensor, scene, aerosol, seed, name = DEMO
    demo = ROOT / "smokeclean" / "data" / name
    cloud = simulate_scan(sensor, scene, aerosol, seed=seed)
    smokeclean.save(cloud, demo)
    print(_summary(demo, [cloud]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
