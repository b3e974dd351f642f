"""Runs over many inputs: finding scans and sessions (:mod:`.discovery`), their poses
(:mod:`.poses`), the one loop with one failure policy (:mod:`.runner`) and the job that cleans
one scan file and writes its outputs (:mod:`.scan_job`)."""
