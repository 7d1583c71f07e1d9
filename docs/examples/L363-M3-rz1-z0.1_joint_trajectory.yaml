# The L363 Modification-3 design r_z = 1, zeta = 0.1 (f1 = 6.839 Hz) as a
# trajectory_msgs/JointTrajectory, as `ros2 topic echo` prints it: four waypoints
# with velocities (cubic Hermite between them reproduces the design exactly).
header:
  stamp:
    sec: 0
    nanosec: 0
  frame_id: ''
joint_names:
- joint1
points:
- positions:
  - 0.0
  velocities:
  - 0.0
  accelerations: []
  effort: []
  time_from_start:
    sec: 0
    nanosec: 0
- positions:
  - 0.3894238565340355
  velocities:
  - 1.8260452642646685
  accelerations: []
  effort: []
  time_from_start:
    sec: 0
    nanosec: 426521581
- positions:
  - 0.6577736946625623
  velocities:
  - 1.8260452642646685
  accelerations: []
  effort: []
  time_from_start:
    sec: 0
    nanosec: 573478419
- positions:
  - 1.0471975511965976
  velocities:
  - 0.0
  accelerations: []
  effort: []
  time_from_start:
    sec: 1
    nanosec: 0
---
