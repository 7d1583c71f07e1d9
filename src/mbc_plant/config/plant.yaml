# Parameters of the plant node (mbc_plant.plant_node):
#   ros2 run mbc_plant plant --ros-args --params-file <prefix>/share/mbc_plant/config/plant.yaml
# Everything about a trial (arm, rig, calibration, modes) comes from the trial descriptor on
# /mbc/trial, not from parameters; rig numbers live in mbc_plant.core.rig only.
plant:
  ros__parameters:
    # Longest wait (wall s) for DDS to match this node's endpoints before ready ERROR.
    match_timeout_s: 10.0
