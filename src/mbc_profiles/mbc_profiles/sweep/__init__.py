"""Running a design of experiments: what to run (request), where it goes (output), and engines."""
