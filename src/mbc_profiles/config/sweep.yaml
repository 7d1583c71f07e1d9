# Parameters of the graph sweep and of the profile server:
#   ros2 run mbc_profiles sweep  --ros-args --params-file <prefix>/share/mbc_profiles/config/sweep.yaml
#   ros2 run mbc_profiles server --ros-args --params-file <prefix>/share/mbc_profiles/config/sweep.yaml
# The values below are the defaults (the paper's design of experiments, SPEC §3); every
# parameter with its type, range and meaning: ros2 run mbc_profiles sweep --help (server --help).
sweep:
  ros__parameters:
    # arm_file, task_file, arms, families: empty by default (the shipped arms L363, L500
    # with their tasks, every arm, each task's families), and an empty array cannot be
    # written here (rcl reads [] as no value); give them to change them, e.g.
    #   arm_file: [my_arm.yaml]   task_file: [my_task.yaml]   arms: [L363]   families: [M2]
    # design_f1_hz, plant_f1_hz (one value per arm run): unset = each task's and arm file's.
    trajectory: ""          # the trajectory family's file: CSV, YAML or a rosbag2 bag
    trajectory_joint: ""    # its joint, when a JointTrajectory has several
    trajectory_topic: ""    # its topic, when a bag has several JointTrajectory topics
    reference: [auto]       # auto, none, or trial ids (one per arm): the reductions' reference
    t_r_s: 0.0              # residual time, s, one for every trial; 0 = the tasks' (paper: 3 s)
    control_rate_hz: 1000.0
    daq_rate_hz: 617.0      # 100, 256, 512 or 617 (50 is below the 30 Hz filter's Nyquist)
    noise_rms_mg: 1.5
    noise_seed: 0
    calibrate_plant: true
    output_dir: ""          # empty: bags/<sweep-id>/ and the bags/latest link
    window: 200             # flow control, ticks ahead of the analyzer
    progress_every: 50      # progress period M, ticks (<= window / 2)
    trial_timeout_s: 30.0   # wall seconds of silence before a trial fails
    real_time: false        # true: pace ticks on the wall clock (live viewing)
    external_nodes: false   # true: plant, glink, analyzer run as separate processes
    on_failure: "continue"  # or "stop": end the sweep at the first failed trial
    report: true            # write report.html, tables/ and figures/ at the end
    jobs: 1                 # 1..16 worker processes (a private graph each); 2 = both cores here
    executor: "drain"       # or "events" / "single": rclpy's executors (same results, slower)
    observe_domain: -1      # -1: private graph; N: public on ROS domain N (README "Safety")
    cluster: ""             # tcp://host:8786: on a Dask cluster's workers (README, several machines)
    # Grid overrides for every arm (arrays of numbers), e.g. m1_r_z: [1, 2]; unset = paper's
    # (TRAP: trap_t_a_s, trap_t_c_s, trap_t_d_s in s, default [0.25, 0.5], [0, 0.5], [0.25, 0.5]).
    # Shapers and S-curve: zvd_zeta, zvd_cruise_fraction, ei_tolerance, scurve_jerk_periods, …
    # (docs/ARM_AND_TASK_FILES.md). Robustness: plant_f1_scales: [0.9, 1.0, 1.1] and
    # plant_damping_scales run the designs on scaled plants too (docs/COMPARE.md); unset = [1].
server:
  ros__parameters:
    window: 200
    progress_every: 50
    trial_timeout_s: 30.0
    real_time: false
    ready_nodes: ["plant", "glink", "analyzer"]
    # Standalone only (ros2 run mbc_profiles server): one trial, any arm and parameters.
    trial_id: "L363-M1-rz1-z0.1-rc0"
    trajectory: ""          # a trajectory trial's file (trial_id L363-trajectory)
    trajectory_joint: ""
    trajectory_topic: ""
    arm_file: ""            # empty: the shipped arm trial_id names
    task_file: ""           # empty: that arm's shipped task
    output_dir: "bags"
    t_r_s: 3.0
    noise_seed: 0
