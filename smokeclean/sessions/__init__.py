"""Mapping sessions: folders of scans with poses, and ROS bags, cleaned scan by scan."""
