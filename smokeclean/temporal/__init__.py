"""Temporal evidence: the scans of a session judge each other.

A session is many views of one place with known poses. Rock is seen again from every pose;
smoke drifts, dust is thrown up anew every frame, snow falls through, and people and vehicles
move. For every point of a scan, the scans around it in time (:mod:`.window`) say whether
their beams ended on it, passed through its place or were hidden before it (:mod:`.views`,
:mod:`.evidence`); points that other views see through together and that move as one body are
people or vehicles (:mod:`.bodies`); and one decision per point comes from the scan's own
cleaning and that evidence (:mod:`.decide`). :mod:`.session` runs it over a session with a
sliding window. Pure numpy and scipy: no files, no printing.

>>> from smokeclean.temporal import clean_session                       # doctest: +SKIP
>>> results = clean_session(zip(scans, own_results), poses, times)      # doctest: +SKIP
"""

from smokeclean.stages.temporal import TemporalConfig
from smokeclean.temporal.evidence import Evidence, scan_evidence
from smokeclean.temporal.session import TemporalResult, clean_session, judge, prepare
from smokeclean.temporal.views import RangeImage, look, range_image
from smokeclean.temporal.window import neighbours, session_windows, sliding

__all__ = ["Evidence", "RangeImage", "TemporalConfig", "TemporalResult", "clean_session",
           "judge", "look", "neighbours", "prepare", "range_image", "scan_evidence",
           "session_windows", "sliding"]
