"""Which scans become keyframes, by the rules of DLO, DLIO and LIO-SAM.

* DLO and DLIO (``OdomNode::updateKeyframes``): the first scan is a keyframe; a later scan is one
  when its distance d to the nearest keyframe exceeds the distance threshold, or when d is
  within it, the rotation to that keyframe exceeds the angle threshold (45 degrees) and at most
  one keyframe lies within 1.5 x the distance threshold. The distance threshold adapts to the
  scan's *spaciousness* s, a low-pass median range (s_k = 0.95 s_(k-1) + 0.05 median_k, starting
  at the first median): DLO steps it (``setAdaptiveParams``: 10 m above s = 20 m, 5 m above
  10 m, 1 m above 5 m, else 0.5 m), DLIO clamps it (s within [0.5, 5] m).
* LIO-SAM (``mapOptimization::saveFrame``): scans are processed every ``mappingProcessInterval``
  (0.15 s); a processed scan is a keyframe when it is the first, or it moved at least 1 m or
  turned at least 0.2 rad in roll, pitch or yaw from the last keyframe.

Poses are 4x4 sensor-to-world matrices.
"""

from __future__ import annotations

import numpy as np

ROTATION_DEG = 45.0           # DLO's and DLIO's keyframe/threshR (cfg/params.yaml)
LIOSAM_DISTANCE_M = 1.0       # surroundingkeyframeAddingDistThreshold
LIOSAM_ANGLE_RAD = 0.2        # surroundingkeyframeAddingAngleThreshold
LIOSAM_INTERVAL_S = 0.15      # mappingProcessInterval


def spaciousness(median_ranges_m: np.ndarray) -> np.ndarray:
    """s_k = 0.95 s_(k-1) + 0.05 m_k with s_0 = m_0 (DLO's and DLIO's ``computeSpaciousness``)."""
    out = np.empty(len(median_ranges_m))
    previous = float(median_ranges_m[0]) if len(median_ranges_m) else 0.0
    for k, median in enumerate(median_ranges_m):
        previous = 0.95 * previous + 0.05 * float(median)
        out[k] = previous
    return out


def dlo_distance_m(spaciousness_m: np.ndarray) -> np.ndarray:
    """DLO's adaptive keyframe distance: 10, 5, 1 or 0.5 m by spaciousness."""
    s = np.asarray(spaciousness_m, dtype=np.float64)
    return np.select([s > 20.0, s > 10.0, s > 5.0], [10.0, 5.0, 1.0], 0.5)


def dlio_distance_m(spaciousness_m: np.ndarray) -> np.ndarray:
    """DLIO's adaptive keyframe distance: the spaciousness within [0.5, 5] m."""
    return np.clip(np.asarray(spaciousness_m, dtype=np.float64), 0.5, 5.0)


def rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation between the rotation parts of poses ``a`` and ``b``."""
    relative = a[:3, :3] @ b[:3, :3].T
    cos = np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)))


def dlo_keyframes(poses: np.ndarray, distance_m: np.ndarray,
                  max_rotation_deg: float = ROTATION_DEG) -> list[int]:
    """Keyframe scan indices by DLO's and DLIO's rule, ``distance_m`` the threshold per scan."""
    if not len(poses):
        return []
    keys = [0]
    for k in range(1, len(poses)):
        gaps = np.linalg.norm(poses[keys, :3, 3] - poses[k, :3, 3], axis=1)
        nearest = int(np.argmin(gaps))
        turned = rotation_deg(poses[k], poses[keys[nearest]]) > max_rotation_deg
        nearby = int((gaps <= 1.5 * distance_m[k]).sum())
        if gaps[nearest] > distance_m[k] or (turned and nearby <= 1):
            keys.append(k)
    return keys


def euler_zyx(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) (PCL's
    ``getTranslationAndEulerAngles``)."""
    roll = float(np.arctan2(rotation[2, 1], rotation[2, 2]))
    pitch = float(np.arcsin(np.clip(-rotation[2, 0], -1.0, 1.0)))
    yaw = float(np.arctan2(rotation[1, 0], rotation[0, 0]))
    return roll, pitch, yaw


def liosam_keyframes(poses: np.ndarray, times_s: np.ndarray,
                     distance_m: float = LIOSAM_DISTANCE_M, angle_rad: float = LIOSAM_ANGLE_RAD,
                     interval_s: float = LIOSAM_INTERVAL_S) -> list[int]:
    """Keyframe scan indices by LIO-SAM's rule (see the module docstring)."""
    keys: list[int] = []
    last_processed = -np.inf
    for k, (pose, time) in enumerate(zip(poses, times_s)):
        if time - last_processed < interval_s:
            continue
        last_processed = time
        if not keys:
            keys.append(k)
            continue
        between = np.linalg.inv(poses[keys[-1]]) @ pose
        angles = np.abs(euler_zyx(between[:3, :3]))
        if np.linalg.norm(between[:3, 3]) >= distance_m or (angles >= angle_rad).any():
            keys.append(k)
    return keys
