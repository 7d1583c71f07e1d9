"""`ros2 run mbc_profiles compare` (issue 12): its summary.json schema, report and CLI."""
