"""One decision per point from a scan's own cleaning and the evidence of the scans around it.

With ``removed`` the scan's own verdict (any stage code but kept and beyond r_max), in order:

1. a point of a moving body (:mod:`smokeclean.temporal.bodies`) is kept, or removed under
   MOVING (15) when ``moving`` is ``remove``;
2. a persistent point (supported tightly by most views, seen through by none) is kept: a dark
   tyre in the smoke is a surface every pose sees again; a point of a bright group that was
   not found moving (:mod:`.bodies`: a mover too far or too fast to match) keeps its own
   verdict (neither rule 3 nor 4 applies to it);
3. a transient dark point (seen through by ``min_through`` views and by ``through_ratio`` of
   those that saw through or supported it, I <= ``dark_ratio`` x the surfaces' intensity) is
   removed: aerosol that drifted away, dust thrown up anew, snow that fell through; so is a
   dark point of the shell (nearer than ``shell_m``) that SHELL_VIEWS views saw unhidden, none
   supported tightly and at most SHELL_SUPPORTED supported: the aerosol round a sensor inside
   it, which moves with the sensor, where a surface would be seen again;
4. with ``vote``, any other point takes the verdict of most of the scans that saw it: its own,
   and one per supporting view, that view's own verdict on its return there (a tie keeps the
   point's own), so the scans that see one smoke front or one dark wall agree; a bright point
   its own cleaning kept stays (the views around a walker in the smoke removed the smoke);
5. anything else keeps its own verdict.

After these rules (:func:`smokeclean.temporal.session.judge`), a group of removed points
beyond ``shell_m`` that is a surface of its own scan, with its fragments, is kept
(:func:`smokeclean.temporal.bodies.removed_surfaces`): a person or a dark object in the smoke.

A point removed here that its own cleaning kept gets TEMPORAL (14); a point still removed keeps
its stage's code; beyond r_max (code 1) is left as it is.
"""

from __future__ import annotations

import numpy as np

from smokeclean.stages import BEYOND_R_MAX, KEPT, MOVING, TEMPORAL
from smokeclean.stages.temporal import TemporalConfig
from smokeclean.temporal.evidence import Evidence

# The shell: a dark point nearer than shell_m that at least this many views saw unhidden ...
SHELL_VIEWS = 3
# ... none tightly supported and at most this many supported, is aerosol.
SHELL_SUPPORTED = 1


def decide(stage: np.ndarray, evidence: Evidence, dark: np.ndarray, body: np.ndarray,
           cfg: TemporalConfig, solid: np.ndarray | None = None,
           ranges_m: np.ndarray | None = None) -> np.ndarray:
    """(N,) uint8 stage codes after the rules of the module docstring; ``stage`` holds the
    scan's own codes, ``dark``, ``body`` and ``solid`` (N,) bool, ``ranges_m`` the points'
    ranges (without them, no shell)."""
    stage = np.asarray(stage, dtype=np.uint8)
    judged = stage != BEYOND_R_MAX
    removed = judged & (stage != KEPT)
    verdict = removed.copy()
    if cfg.vote:
        kept_support = evidence.supported - evidence.supported_removed
        votes_removed = removed + evidence.supported_removed.astype(np.int64)
        votes_kept = ~removed + kept_support.astype(np.int64)
        verdict = np.where(votes_removed == votes_kept, removed, votes_removed > votes_kept)
        verdict &= removed | dark  # a bright point the scan kept is not aerosol
    transient = evidence.transient(cfg.min_through, cfg.through_ratio) & dark
    if ranges_m is not None:  # the shell round a sensor inside the aerosol
        transient |= dark & (ranges_m < cfg.shell_m) & \
            evidence.unsupported(SHELL_VIEWS, SHELL_SUPPORTED)
    persistent = evidence.persistent(cfg.persist_views, cfg.persist_share, cfg.persist_kept)
    verdict = np.where(persistent, False, verdict | transient)
    if solid is not None:  # a bright group not found moving keeps its own verdict
        verdict = np.where(solid & ~persistent, removed, verdict)
    out = np.where(verdict, np.where(removed, stage, TEMPORAL), KEPT).astype(np.uint8)
    out[body] = MOVING if cfg.moving == "remove" else KEPT
    out[~judged] = stage[~judged]
    return out
