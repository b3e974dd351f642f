"""Intensity models: how a sensor finds an aerosol echo, what it reports for each return, and
which weak returns it loses.

The geometry (:mod:`smokeclean.sim.raycast`) gives every beam its first return: a surface of
reflectivity rho at range r with incidence cosine c, or an aerosol at range s with the extinction
sigma there; tau is the one-way optical depth of the aerosol in front of the return. A model
turns that into a detection and a reported intensity. Three models:

``velodyne`` (calibrated reflectivity, integer counts 0-255): range-compensated, so it does not
fall with range; only the effective reflectivity counts,

    v = 100 * rho_eff * exp(-2 tau) * G + 0.3 N,    I = clip(floor(v), 0, 255),

rho_eff = rho * (0.3 + 0.7 c) for a surface (rough surfaces stay visible at grazing angles),
G a unit-mean Gamma speckle (shape 8 on surfaces, 4 on aerosols), N standard normal count noise.
Truncation makes every return with v < 1 an exact 0: snow, some dust, dark rubber, glass, slush.

``ouster`` (photon signal, 16-bit integers 0-65535): not range-compensated; it falls with the
square of the range and carries shot noise,

    lambda = 5e4 * rho_eff * exp(-2 tau) * G / (r^2 + 1 m^2),    I = min(Poisson(lambda), 65535),

so far and grazing surfaces and snow come out at a few photons or exactly 0, while an aerosol a
few metres away is dim only next to the surfaces at its own range.

Both realistic models find an aerosol echo where it first crosses a threshold: the first point
along the beam where sigma(s) g(s) exp(-2 tau(s)) >= 0.4 /m (log-normal from beam to beam,
sigma_ln 0.25; g the detection efficiency of :mod:`~smokeclean.sim.raycast`), so a dense cloud
returns from its front and neighbouring beams see it at nearly the same range, and thin aerosol
(haze) returns nothing. They lose a surface return with probability exp(-(P / P0)^2),
P = rho_eff * exp(-2 tau) / r^2 the received power and P0 = 0.1 / (max_range / 2)^2: a 10 %
target at half the sensor's maximum range is seen 63 % of the time, dark ground thins out with
range. Aerosol targets have an equivalent reflectivity (that of a white Lambertian plate
returning the same power):

* volume aerosols (smoke, haze, dust): rho_eq = pi / (2 S) * (1 - exp(-2 sigma L)), with
  the lidar ratio S (extinction over backscatter: 30 sr smoke and dust, 50 sr haze) and the
  pulse half-length L = 0.75 m: a dense cloud saturates at pi / (2 S), about 5 counts of 100,
  before the attenuation in front of the echo;
* snow flakes: rho_eq = 0.8 * (d / D(s))^2, the flake (diameter d, log-normal, median 0.8 mm,
  sigma_ln 0.6) covering a small part of the beam footprint D(s) = 8 mm + 3 mrad * s.

``legacy`` is the earlier continuous model, kept for comparison and reproducing earlier data bit
for bit: the aerosol return drawn from the hazard H(s) = e (exponential), 100 * rho *
(0.25 + 0.75 c) / (1 + (r / 15 m)^2) * exp(-2 tau) * speckle for surfaces, a Weibull draw of a
few counts for aerosols, a detection floor of 0.35, times the sensor's ``intensity_scale``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

from smokeclean.errors import ConfigError
from smokeclean.sim import codes


@dataclass(frozen=True)
class Returns:
    """The first return of every beam, before a sensor reports it (arrays of one value a beam).

    ``surface`` and ``aerosol`` are disjoint; ``range_m`` is the distance of the return (0 where
    there is none), ``tau`` the one-way optical depth in front of it."""
    surface: np.ndarray        # bool: the beam reaches a surface within the sensor's range
    aerosol: np.ndarray        # bool: the first return comes from an aerosol
    range_m: np.ndarray
    reflectivity: np.ndarray   # surface reflectivity rho
    cos_incidence: np.ndarray
    tau: np.ndarray
    sigma: np.ndarray          # extinction at the aerosol return, 1/m
    kind: np.ndarray           # aerosol source code (uint8)


# --------------------------------------------------------------------------------------------
# legacy

SURFACE_GAIN = 100.0        # counts for reflectivity 1 at normal incidence, near range
FALLOFF_M = 15.0            # soft range falloff 1 / (1 + (r / FALLOFF_M)^2)
INCIDENCE_FLOOR = 0.25      # incidence term 0.25 + 0.75 cos(theta): grazing walls stay visible
DETECTION_FLOOR = 0.35      # returns weaker than this are not reported
SPECKLE_SIGMA = 0.12        # log-normal multiplicative intensity noise

# Aerosol returns: intensity Weibull(scale, shape) * density factor * falloff.
AEROSOL_WEIBULL = {codes.SOURCE_SMOKE: (3.0, 2.2), codes.SOURCE_HAZE: (1.6, 2.0),
                   codes.SOURCE_DUST: (2.5, 1.8), codes.SOURCE_SNOW: (1.2, 1.5)}


class LegacyModel:
    """Continuous intensities on a 0-255 reference scale times the sensor's scale."""

    name = "legacy"

    def return_threshold(self, e_return: np.ndarray) -> None:
        """None: the aerosol return is drawn from the hazard, H(s) = e_return."""

    def draw(self, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
        weibull_e = rng.standard_exponential(n)
        speckle = np.exp(SPECKLE_SIGMA * rng.standard_normal(n) - 0.5 * SPECKLE_SIGMA ** 2)
        return {"weibull_e": weibull_e, "speckle": speckle}

    def report(self, ret: Returns, draws: dict, sensor, rng: np.random.Generator):
        """(kept, intensity) per beam."""
        falloff_s = 1.0 / (1.0 + (np.where(ret.surface, ret.range_m, 0.0) / FALLOFF_M) ** 2)
        i_surface = (SURFACE_GAIN * ret.reflectivity
                     * (INCIDENCE_FLOOR + (1 - INCIDENCE_FLOOR) * ret.cos_incidence)
                     * falloff_s * np.exp(-2.0 * ret.tau) * draws["speckle"])
        scale = np.ones(len(ret.kind))
        shape = np.ones(len(ret.kind))
        for code, (a, g) in AEROSOL_WEIBULL.items():
            m = ret.kind == code
            scale[m], shape[m] = a, g
        density_factor = 0.7 + 0.6 * np.minimum(ret.sigma, 1.0)
        s_safe = np.where(ret.aerosol, ret.range_m, 0.0)
        i_aerosol = (scale * draws["weibull_e"] ** (1.0 / shape) * density_factor
                     / (1.0 + (s_safe / FALLOFF_M) ** 2))
        keep = (ret.surface & (i_surface >= DETECTION_FLOOR)) | \
            (ret.aerosol & (i_aerosol >= DETECTION_FLOOR))
        intensity = np.where(ret.aerosol, i_aerosol, i_surface) * sensor.intensity_scale
        return keep, np.minimum(intensity, sensor.intensity_max)


# --------------------------------------------------------------------------------------------
# realistic models

INCIDENCE_BASE = 0.3          # rho_eff = rho * (0.3 + 0.7 cos(theta))
SPECKLE_SHAPE_SURFACE = 8.0   # unit-mean Gamma speckle of a surface return
SPECKLE_SHAPE_AEROSOL = 4.0   # ... and of a volume or flake return (few speckle cells)
PULSE_HALF_LENGTH_M = 0.75    # L: depth of aerosol that adds to one return
LIDAR_RATIO_SR = {codes.SOURCE_SMOKE: 30.0, codes.SOURCE_HAZE: 50.0, codes.SOURCE_DUST: 30.0}
SNOW_REFLECTIVITY = 0.8
FLAKE_MEDIAN_M = 0.0008       # flake diameter: log-normal, median 0.8 mm,
FLAKE_SIGMA_LN = 0.6          # sigma of ln(d) 0.6
FOOTPRINT_M = 0.008           # beam footprint D(s) = 8 mm + 3 mrad * s
DIVERGENCE_RAD = 0.003
DETECTION_REFLECTIVITY = 0.1  # P0: a 10 % target at half the maximum range ...
DETECTION_SHAPE = 2.0         # ... seen with probability 1 - exp(-(P / P0)^2)
ECHO_THRESHOLD = 0.4          # 1/m: a volume echo sigma g exp(-2 tau) above it triggers a return
ECHO_THRESHOLD_SPREAD = 0.25  # sigma of ln(threshold) from beam to beam


def aerosol_reflectivity(ret: Returns, flake_z: np.ndarray) -> np.ndarray:
    """Equivalent Lambertian reflectivity of every aerosol return (0 elsewhere).

    Volume: rho_eq = pi / (2 S) * (1 - exp(-2 sigma L)); snow: 0.8 * (d / D(s))^2."""
    rho = np.zeros(len(ret.kind))
    for code, ratio in LIDAR_RATIO_SR.items():
        m = ret.aerosol & (ret.kind == code)
        rho[m] = np.pi / (2.0 * ratio) * -np.expm1(-2.0 * ret.sigma[m] * PULSE_HALF_LENGTH_M)
    snow = ret.aerosol & (ret.kind == codes.SOURCE_SNOW)
    diameter = FLAKE_MEDIAN_M * np.exp(FLAKE_SIGMA_LN * flake_z[snow])
    footprint = FOOTPRINT_M + DIVERGENCE_RAD * ret.range_m[snow]
    rho[snow] = SNOW_REFLECTIVITY * (diameter / footprint) ** 2
    return rho


class _RealisticModel:
    """Shared by the realistic models: echo threshold, effective reflectivity, speckle, surface
    detection."""

    name = ""
    intensity_max = 0.0

    def return_threshold(self, e_return: np.ndarray) -> np.ndarray:
        """Per-beam echo threshold (1/m), log-normal about ECHO_THRESHOLD, from the beam's
        exponential variate."""
        return ECHO_THRESHOLD * np.exp(ECHO_THRESHOLD_SPREAD * ndtri(-np.expm1(-e_return)))

    def draw(self, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
        return {
            "detect_u": rng.random(n),
            "speckle_surface": rng.gamma(SPECKLE_SHAPE_SURFACE, 1 / SPECKLE_SHAPE_SURFACE, n),
            "speckle_aerosol": rng.gamma(SPECKLE_SHAPE_AEROSOL, 1 / SPECKLE_SHAPE_AEROSOL, n),
            "noise": rng.standard_normal(n),
            "flake_z": rng.standard_normal(n),
        }

    def report(self, ret: Returns, draws: dict, sensor, rng: np.random.Generator):
        """(kept, intensity) per beam: integer-valued float64 on the model's scale."""
        rho_surface = ret.reflectivity * (INCIDENCE_BASE + (1 - INCIDENCE_BASE) * ret.cos_incidence)
        rho_eff = np.where(ret.aerosol, aerosol_reflectivity(ret, draws["flake_z"]), rho_surface)
        speckle = np.where(ret.aerosol, draws["speckle_aerosol"], draws["speckle_surface"])
        signal = rho_eff * np.exp(-2.0 * ret.tau)
        range_m = np.where(ret.surface | ret.aerosol, ret.range_m, 1.0)
        power_ref = DETECTION_REFLECTIVITY / (0.5 * sensor.max_range_m) ** 2
        seen = -np.expm1(-(signal / range_m ** 2 / power_ref) ** DETECTION_SHAPE)
        keep = ret.aerosol | (ret.surface & (draws["detect_u"] < seen))
        counts = self.counts(signal * speckle, range_m, draws, rng)
        return keep, np.clip(counts, 0.0, self.intensity_max)

    def counts(self, signal, range_m, draws, rng) -> np.ndarray:
        raise NotImplementedError


class VelodyneModel(_RealisticModel):
    """Calibrated reflectivity counts: floor(100 rho_eff T G + 0.3 N), range-compensated."""

    name = "velodyne"
    intensity_max = 255.0
    GAIN = 100.0
    NOISE_COUNTS = 0.3

    def counts(self, signal, range_m, draws, rng) -> np.ndarray:
        return np.floor(self.GAIN * signal + self.NOISE_COUNTS * draws["noise"])


class OusterModel(_RealisticModel):
    """Photon signal: Poisson(5e4 rho_eff T G / (r^2 + 1 m^2)), falls with range."""

    name = "ouster"
    intensity_max = 65535.0
    PHOTONS = 5e4
    NEAR_M = 1.0

    def counts(self, signal, range_m, draws, rng) -> np.ndarray:
        mean = self.PHOTONS * signal / (range_m ** 2 + self.NEAR_M ** 2)
        return rng.poisson(np.minimum(mean, 1e6)).astype(np.float64)


INTENSITY_MODELS = {m.name: m for m in (VelodyneModel(), OusterModel(), LegacyModel())}


def get_intensity_model(name: str | None, sensor):
    """The model called ``name``; None: the sensor's own (``sensor.intensity_model``)."""
    key = sensor.intensity_model if name is None else str(name).lower()
    try:
        return INTENSITY_MODELS[key]
    except KeyError:
        raise ConfigError(f"unknown intensity model '{name}'; choose one of: "
                          f"{', '.join(INTENSITY_MODELS)}") from None
