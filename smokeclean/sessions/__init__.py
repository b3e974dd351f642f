"""Runs over many inputs: a session's scans behind one interface (:mod:`.source`, with the scan
files of :mod:`.folder` and the bags of :mod:`.bag`), finding them (:mod:`.discovery`), the
robot's velocities (:mod:`.velocity`), the one loop with one failure policy (:mod:`.runner`),
the job that cleans one scan file (:mod:`.scan_job`), and whole sessions, resumable
(:mod:`.batch`, :mod:`.resume`)."""
