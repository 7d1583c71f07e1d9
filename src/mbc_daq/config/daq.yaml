# Parameters of the DAQ nodes (mbc_daq.glink_node, mbc_daq.analyzer_node):
#   ros2 run mbc_daq glink    --ros-args --params-file <prefix>/share/mbc_daq/config/daq.yaml
#   ros2 run mbc_daq analyzer --ros-args --params-file <prefix>/share/mbc_daq/config/daq.yaml
# G-Link rate, noise, seed, filter cut-off and the bag directory of each trial come from the
# trial descriptor on /mbc/trial (set them on the sweep), not from these parameters.
glink:
  ros__parameters:
    match_timeout_s: 10.0
analyzer:
  ros__parameters:
    match_timeout_s: 10.0
    compression: zstd     # zstd | lz4 | none (rosbag2's own default is none)
    fsync: true           # fsync each bag before its metadata.yaml is written
    write_thread: auto    # auto | on | off: each bag's chunks zstd'd and written on its own thread
    overwrite: false      # true: replace an existing bag in a trial's bag_dir
    heartbeat_s: 0.5      # progress heartbeat period (diagnosis of stalls only)
