"""Runs over many inputs: finding scans and sessions (:mod:`.discovery`), their poses
(:mod:`.poses`) and velocities (:mod:`.velocity`), ROS bags (:mod:`.rosbag`), the one loop with
one failure policy (:mod:`.runner`), the job that cleans one scan file (:mod:`.scan_job`) and
whole sessions, resumable (:mod:`.batch`)."""
