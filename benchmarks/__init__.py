"""The benchmark suite of issue 6 (`make bench`): figures side by side, never timed tests."""
