"""The options of a session's one decision (:mod:`smokeclean.sessions.session_fit`): not a
stage of one cloud but what ``batch`` fixes once for every scan of a session, with its own
config section ``session``."""

from __future__ import annotations

from dataclasses import dataclass

from smokeclean.options import Section, option


@dataclass(frozen=True)
class SessionConfig(Section):
    SECTION = "session"
    decide_once: bool = option(True, "batch: the aerosol stage's intensity scale (range "
                               "compensation) fitted once per session from a sample of its "
                               "scans, as a map fits it, not per scan")
    sample_scans: int = option(16, "... from this many scans spread evenly over the session",
                               unit="scans", lo=1, hi=1000)
    sample_stride: int = option(4, "... every this many points of each sampled scan",
                                unit="points", lo=1)
    stretch_gate: bool = option(True, "batch: the scans of a stretch whose sampled scans' own "
                                "gates collapsed (below half the session's median: the sensor "
                                "inside the aerosol) use the session's median gate I_th")
