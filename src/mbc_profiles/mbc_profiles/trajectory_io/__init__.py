"""Reading trajectories of one's own: CSV, YAML samples, JointTrajectory (YAML or bag)."""
