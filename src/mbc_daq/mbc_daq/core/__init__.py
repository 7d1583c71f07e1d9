"""Numeric core of the DAQ and analyzer: no ROS imports here (SPEC §4 decision 1)."""
