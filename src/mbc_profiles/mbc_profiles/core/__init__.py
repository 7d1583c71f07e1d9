"""Numeric core of the profiles and the design of experiments: no ROS imports here (SPEC §4)."""
