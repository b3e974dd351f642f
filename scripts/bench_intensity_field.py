#!/usr/bin/env python
"""Which field of an Ouster cloud the `default` preset should read: `intensity` or
`reflectivity`.

An Ouster driver writes both for every return: `intensity`, the photon signal, which falls with
the square of the range, and `reflectivity`, the same return calibrated for range (a percentage
for diffuse targets, 8 bits). The simulator's `ouster` model gives the photon signal; this
script adds the reflectivity an Ouster derives from it,

    reflectivity = clip(floor(100 * I * (r^2 + 1 m^2) / 5e4), 0, 255)   (uint16),

which inverts the model's lambda = 5e4 rho T G / (r^2 + 1 m^2), shot noise included, and, as a
second reading, `reflectivity_v`: the `velodyne` model's calibrated counts of the same returns
(same seed, so the same points and labels, but without the shot noise of few photons). Each
scan is then cleaned three times by `default`, reading each of the three fields, and scored
against its labels. Nothing is tuned here; the variants are the OS1-64 and OS0-128 scenes of
the simulator with seeds never used for tuning (20-23), and clean scans as controls.

    python scripts/bench_intensity_field.py                  # about 15 minutes (docs/quality.md)
    python scripts/bench_intensity_field.py --seeds 20 --variants os1-64/tunnel/smoke
"""

from __future__ import annotations

import argparse

import numpy as np

VARIANTS = [
    ("os1-64", "tunnel", "smoke"), ("os1-64", "junction", "smoke+dust"),
    ("os1-64", "tunnel", "dust"), ("os1-64", "yard", "dust"), ("os1-64", "road", "snow"),
    ("os0-128", "tunnel", "haze"), ("os0-128", "junction", "smoke+dust"),
    ("os0-128", "yard", "dust"), ("os0-128", "road", "snow"),
]
CONTROLS = [("os1-64", "tunnel", "none"), ("os0-128", "yard", "none")]
FIELDS = ("intensity", "reflectivity", "reflectivity_v")
PHOTONS, NEAR_M = 5e4, 1.0  # the ouster model's lambda = PHOTONS rho / (r^2 + NEAR_M^2)


def ouster_cloud(sensor: str, scene: str, aerosol: str, seed: int):
    """A simulated Ouster scan with the photon signal and both reflectivity readings."""
    from smokeclean.sim import simulate_scan

    cloud = simulate_scan(sensor, scene, aerosol, seed=seed, intensity_model="ouster")
    calibrated = simulate_scan(sensor, scene, aerosol, seed=seed, intensity_model="velodyne")
    for axis in ("x", "y", "z", "label"):
        assert np.array_equal(cloud.fields[axis], calibrated.fields[axis]), axis
    range_m = np.linalg.norm(cloud.positions, axis=1)
    photons = cloud.fields["intensity"].astype(np.float64)
    reflectivity = np.floor(100 * photons * (range_m ** 2 + NEAR_M ** 2) / PHOTONS)
    cloud = cloud.with_field("reflectivity", np.clip(reflectivity, 0, 255).astype(np.uint16))
    return cloud.with_field("reflectivity_v", calibrated.fields["intensity"].astype(np.uint16))


def score(cloud, field: str):
    import smokeclean
    from smokeclean.analysis.metrics import count

    result = smokeclean.clean(cloud, input_intensity_field=field)
    return count(cloud.column("label"), result.smoke_mask, cloud.positions)


def cell(total) -> str:
    return (f"{total.f1:.3f} / {total.env_kept:.2%} / {total.env_kept_near:.2%} / "
            f"{total.objects_kept_frac:.2%}")


def main() -> None:
    from smokeclean.analysis.metrics import pooled

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[20, 21, 22, 23])
    parser.add_argument("--variants", nargs="+", help="sensor/scene/aerosol, e.g. "
                        "os1-64/tunnel/smoke [default: all, and the controls]")
    args = parser.parse_args()
    variants = [tuple(v.split("/")) for v in args.variants] if args.variants else \
        VARIANTS + CONTROLS
    totals = {field: [] for field in FIELDS}
    print("| variant | " + " | ".join(f"{f}: F1 / env kept / within 5 m / objects kept"
                                     for f in FIELDS) + " |")
    print("|---|" + "---|" * len(FIELDS))
    for variant in variants:
        counts = {field: [] for field in FIELDS}
        for seed in args.seeds:
            cloud = ouster_cloud(*variant, seed)
            for field in FIELDS:
                counts[field].append(score(cloud, field))
        cells = []
        for field in FIELDS:
            total = pooled(counts[field])
            if variant[2] != "none":
                totals[field].append(total)
            cells.append(cell(total))
        print(f"| {'/'.join(variant)} | " + " | ".join(cells) + " |", flush=True)
    cells = []
    for field in FIELDS:
        cells.append(cell(pooled(totals[field])))
    print("| **pooled (aerosol variants)** | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
