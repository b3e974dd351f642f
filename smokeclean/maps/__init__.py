"""Cleaning accumulated SLAM maps: trajectories and per-point sensor origins
(:mod:`.trajectory`, :mod:`.origins`), tiles with halos (:mod:`.tiles`), the tiled map run
(:mod:`.clean`), maps built from cleaned sessions (:mod:`.accumulate`) and free-space carving
(:mod:`.carve`)."""
