"""Numeric core of the plant: no ROS imports here (SPEC §4 decision 1)."""
