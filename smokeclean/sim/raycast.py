"""Per-beam physics: ray casting against the scene and Beer-Lambert marching through aerosols.

For each beam (origin o, unit direction d) the surface hit distance r_s comes from Open3D's
``RaycastingScene``. Along the beam, between the sensor's minimum range and the surface (or the
maximum range), the extinction sigma(s) of every aerosol field is sampled at 0.1 m steps (0.25 m
beyond 20 m, 0.5 m beyond 50 m). With a detection efficiency g(s) = 1 / (1 + (s / R_d)^2) for
the weak aerosol backscatter, the intensity model chooses the return rule: the realistic models
return where the echo sigma g exp(-2 tau) first crosses a per-beam threshold; the legacy model
draws the return from the hazard, P(return before s) = 1 - exp(-H(s)), H(s) = integral of
sigma * g ds, by inverting H with an exponential variate. Falling snow adds its own flakes (see
:class:`~smokeclean.sim.aerosol.SnowFall`); the nearer of flake and volume return wins. A beam
that reaches the surface is attenuated by the two-way transmittance exp(-2 tau), tau = integral
of sigma ds up to the surface. Everything is vectorised over beams and steps, in chunks that
bound memory.
"""

from __future__ import annotations

import numpy as np

from smokeclean._open3d import open3d
from smokeclean.sim import codes
from smokeclean.sim.intensity import Returns

DETECTION_RANGE_M = 10.0    # R_d of the aerosol detection efficiency g(s)

# Range noise (m) of aerosol returns drawn inside the volume (the hazard rule): smeared along the
# beam; flakes are not. Echoes that cross a threshold at a cloud's front get the sensor's noise.
AEROSOL_RANGE_NOISE_M = {codes.SOURCE_SMOKE: 0.2, codes.SOURCE_HAZE: 0.3,
                         codes.SOURCE_DUST: 0.1, codes.SOURCE_SNOW: 0.03}

_EDGES = np.concatenate([np.arange(0.0, 20.0, 0.1), np.arange(20.0, 50.0, 0.25),
                         np.arange(50.0, 200.001, 0.5)])
_MAX_SAMPLES = 2_000_000    # samples per chunk


class Raycaster:
    """The scene's meshes in an Open3D ``RaycastingScene`` with per-triangle attributes."""

    def __init__(self, meshes):
        o3d = open3d()
        self._scene = o3d.t.geometry.RaycastingScene()
        offsets, refl, source = {}, [], []
        start = 0
        for mesh in meshes:
            if len(mesh.triangles) == 0:
                continue
            gid = self._scene.add_triangles(
                o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                o3d.core.Tensor(mesh.triangles.astype(np.uint32)))
            offsets[gid] = start
            start += len(mesh.triangles)
            refl.append(mesh.reflectivity)
            source.append(mesh.source)
        self._offset = np.zeros(max(offsets) + 2, np.int64)
        for gid, off in offsets.items():
            self._offset[gid] = off
        self._reflectivity = np.concatenate(refl)
        self._source = np.concatenate(source)

    def cast(self, origin: np.ndarray, directions: np.ndarray):
        """Distance, reflectivity, source and |cos incidence| per ray (distance inf: no hit)."""
        o3d = open3d()
        rays = np.empty((len(directions), 6), np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = directions
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(np.float64)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        pid = ans["primitive_ids"].numpy().astype(np.int64)
        normals = ans["primitive_normals"].numpy().astype(np.float64)
        hit = np.isfinite(t) & (gid != o3d.t.geometry.RaycastingScene.INVALID_ID)
        tri = np.where(hit, self._offset[np.where(hit, gid, 0)] + np.where(hit, pid, 0), 0)
        cos = np.abs(np.einsum("ij,ij->i", normals, directions))
        t = np.where(hit, t, np.inf)
        return t, self._reflectivity[tri], self._source[tri], np.where(hit, cos, 0.0)


def _box_interval(origin, directions, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origin) / directions
        t2 = (hi - origin) / directions
    near = np.nanmax(np.fmin(t1, t2), axis=1)
    far = np.nanmin(np.fmax(t1, t2), axis=1)
    return near, far


def _march(origin, directions, s_a, s_b, fields, e_return, u_kind, threshold=None):
    """Aerosol interaction of every beam between s_a and s_b.

    The first return is where H(s) = integral of sigma g ds reaches the beam's exponential
    variate ``e_return`` (``threshold`` None), or the first point where the echo
    q(s) = sigma(s) g(s) exp(-2 tau(s)) reaches the beam's ``threshold`` (1/m), interpolated
    within the step. Returns tau (extinction integral to s_b), the aerosol return distance
    (nan when none), the aerosol source code, the extinction at the return point and tau up
    to it.
    """
    n = len(directions)
    tau = np.zeros(n)
    tau_ret = np.zeros(n)
    s_ret = np.full(n, np.nan)
    kind = np.zeros(n, np.uint8)
    sigma_ret = np.zeros(n)
    k_a = np.searchsorted(_EDGES, s_a, side="right") - 1
    k_b = np.searchsorted(_EDGES, s_b, side="left")
    counts = np.where(s_b > s_a, k_b - k_a, 0).clip(0)
    cum = np.cumsum(counts)
    start = 0
    while start < n:
        # Beams [start, stop) hold at most _MAX_SAMPLES samples (at least one beam).
        base = cum[start - 1] if start else 0
        stop = max(int(np.searchsorted(cum, base + _MAX_SAMPLES, side="right")), start + 1)
        stop = min(stop, n)
        c = counts[start:stop]
        total = int(c.sum())
        if total:
            ray = np.repeat(np.arange(start, stop), c)
            first = np.cumsum(c) - c
            k = np.arange(total) - np.repeat(first, c) + np.repeat(k_a[start:stop], c)
            lo = np.maximum(_EDGES[k], s_a[ray])
            hi = np.minimum(_EDGES[k + 1], s_b[ray])
            ds = np.maximum(hi - lo, 0.0)
            mid = 0.5 * (lo + hi)
            pts = origin + directions[ray] * mid[:, None]
            per_field = np.stack([f.sample(pts) for f in fields]).astype(np.float64)
            sigma = per_field.sum(axis=0)
            step_tau = sigma * ds
            falloff = 1.0 + (mid / DETECTION_RANGE_M) ** 2   # 1 / g(s)
            tau[start:stop] = np.bincount(ray - start, step_tau, stop - start)
            head = np.minimum(first, total - 1)  # beams with no samples repeat nothing
            tc = np.cumsum(step_tau)
            tau_before = tc - step_tau - np.repeat(tc[head] - step_tau[head], c)
            if threshold is None:
                h = step_tau / falloff
                hc = np.cumsum(h)
                local = hc - np.repeat(hc[head] - h[head], c)
                sel = np.flatnonzero(local >= e_return[ray])
            else:
                echo = sigma / falloff * np.exp(-2.0 * (tau_before + 0.5 * step_tau))
                sel = np.flatnonzero(echo >= threshold[ray])
            if len(sel):
                rays, idx = np.unique(ray[sel], return_index=True)
                j = sel[idx]
                if threshold is None:
                    before = local[j] - h[j]
                    frac = np.clip((e_return[rays] - before) / np.maximum(h[j], 1e-12), 0.0, 1.0)
                else:
                    starts_beam = j == first[rays - start]
                    prev = np.where(starts_beam, 0.0, echo[np.maximum(j - 1, 0)])
                    frac = np.clip((threshold[rays] - prev) / np.maximum(echo[j] - prev, 1e-12),
                                   0.0, 1.0)
                s_ret[rays] = lo[j] + frac * ds[j]
                sigma_ret[rays] = sigma[j]
                tau_ret[rays] = tau_before[j] + frac * step_tau[j]
                # Which aerosol returned: drawn in proportion to each field's extinction there.
                share = np.cumsum(per_field[:, j], axis=0) / np.maximum(sigma[j], 1e-12)
                pick = (share < u_kind[rays][None, :]).sum(axis=0).clip(0, len(fields) - 1)
                kind[rays] = np.array([f.source for f in fields], np.uint8)[pick]
        start = stop
    return tau, s_ret, kind, sigma_ret, tau_ret


def simulate_beams(raycaster: Raycaster, fields: list, sensor, pose: np.ndarray,
                   rng: np.random.Generator, model, snow=None,
                   extra: Raycaster | None = None) -> dict[str, np.ndarray]:
    """One scan: the fields of a Cloud in the sensor frame (x y z intensity ring t label source).

    ``model`` is an intensity model (:mod:`smokeclean.sim.intensity`); ``snow`` a
    :class:`~smokeclean.sim.aerosol.SnowFall` or None; ``extra`` the meshes of this scan's
    moment (movers), cast with the scene: the nearer hit wins."""
    d_sensor, ring, column = sensor.beam_directions()
    n = len(d_sensor)
    rotation, origin = pose[:3, :3], pose[:3, 3]
    d_world = d_sensor @ rotation.T
    # Every random draw is made once per beam, so results do not depend on chunking.
    e_return = rng.standard_exponential(n)
    u_kind = rng.random(n)
    draws = model.draw(rng, n)
    range_noise = rng.standard_normal(n)
    e_snow = rng.standard_exponential(n) if snow is not None else None

    threshold = model.return_threshold(e_return)

    r_surf, reflectivity, source, cos = raycaster.cast(origin, d_world)
    if extra is not None:
        hit = extra.cast(origin, d_world)
        nearer = hit[0] < r_surf
        r_surf, reflectivity, source, cos = (np.where(nearer, new, old) for new, old in
                                             zip(hit, (r_surf, reflectivity, source, cos)))
    s_end = np.minimum(r_surf, sensor.max_range_m)
    s_a = np.full(n, sensor.min_range_m)
    if fields and all(f.bounds is not None for f in fields):
        near = np.full(n, np.inf)
        far = np.full(n, -np.inf)
        for f in fields:
            a, b = _box_interval(origin, d_world, *f.bounds)
            near, far = np.minimum(near, a), np.maximum(far, b)
        s_a = np.maximum(s_a, near)
        s_end_march = np.minimum(s_end, far)
    else:
        s_end_march = s_end
    if fields:
        tau, s_ret, kind, sigma_ret, tau_ret = _march(origin, d_world, s_a, s_end_march, fields,
                                                      e_return, u_kind, threshold)
    else:
        tau, s_ret, kind, sigma_ret = np.zeros(n), np.full(n, np.nan), np.zeros(n, np.uint8), \
            np.zeros(n)
        tau_ret = np.zeros(n)
    if snow is not None:
        s_flake = snow.first_return(np.full(n, sensor.min_range_m), s_end, e_snow)
        first = s_flake < np.where(np.isfinite(s_ret), s_ret, np.inf)
        s_ret = np.where(first, s_flake, s_ret)
        kind = np.where(first, codes.SOURCE_SNOW, kind).astype(np.uint8)
        sigma_ret = np.where(first, 0.0, sigma_ret)
        # Flakes do not attenuate; what lies in front of a flake is the aerosol up to it.
        tau_ret = np.where(first, np.minimum(tau_ret, tau), tau_ret)

    aerosol = np.isfinite(s_ret)
    surface = ~aerosol & np.isfinite(r_surf) & (r_surf >= sensor.min_range_m) & \
        (r_surf <= sensor.max_range_m)
    s_safe = np.where(aerosol, s_ret, 0.0)
    returns = Returns(surface=surface, aerosol=aerosol,
                      range_m=np.where(aerosol, s_safe, np.where(surface, r_surf, 0.0)),
                      reflectivity=reflectivity, cos_incidence=cos,
                      tau=np.where(aerosol, tau_ret, tau), sigma=sigma_ret, kind=kind)
    keep, intensity = model.report(returns, draws, sensor, rng)

    noise_a = np.full(n, sensor.range_noise_m)
    if threshold is None:  # returns from within the volume: smeared along the beam
        for code, sigma_m in AEROSOL_RANGE_NOISE_M.items():
            noise_a[kind == code] = sigma_m
    rng_m = np.where(aerosol, s_safe + noise_a * range_noise,
                     np.where(surface, r_surf, 0.0) + sensor.range_noise_m * range_noise)
    rng_m = np.maximum(rng_m, sensor.min_range_m)
    src = np.where(aerosol, kind, source).astype(np.uint8)
    label = np.full(n, codes.LABEL_ENVIRONMENT, np.uint8)
    label[np.isin(src, codes.OBJECT_SOURCES)] = codes.LABEL_OBJECT
    label[np.isin(src, codes.AEROSOL_SOURCES)] = codes.LABEL_AEROSOL

    pts = d_sensor[keep] * rng_m[keep, None]
    return {
        "x": pts[:, 0].astype(np.float32),
        "y": pts[:, 1].astype(np.float32),
        "z": pts[:, 2].astype(np.float32),
        "intensity": intensity[keep].astype(np.float32),
        "ring": ring[keep],
        "t": (column[keep] / (sensor.columns * sensor.rate_hz)).astype(np.float32),
        "label": label[keep],
        "source": src[keep],
    }
