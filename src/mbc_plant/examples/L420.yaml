# An arm of your own (not the paper's): 420 mm of the paper's epoxy-glass with a
# (0/45/-45/-45/45/0) lay-up and the G-Link 100 mm from the tip, on the paper's drive.
# Copy it, change it; every field, its unit and its range: docs/ARM_AND_TASK_FILES.md.
# No calibration section: the plant is the first-principles model of this file.
arm_file_version: 1
name: L420
length_m: 0.420
section: {width_m: 0.020, thickness_m: 0.003}   # vertical x in the plane of motion
materials:
  epoxy_glass:            # the paper's Table 1 (YAML 1.1 needs the exponent's sign)
    density_kgpm3: 1510
    e1_pa: 40.51e+9
    e2_pa: 13.96e+9
    e3_pa: 13.96e+9
    nu12: 0.22
    nu13: 0.22
    nu23: 0.11
    g12_pa: 3.1e+9
    g13_pa: 3.1e+9
    g23_pa: 1.5e+9
plies:                    # one face to the other; the thicknesses add up to section.thickness_m
  - {material: epoxy_glass, angle_deg: 0, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 45, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: -45, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: -45, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 45, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 0, thickness_m: 0.0005}
sensor:
  mass_kg: 0.054
  distance_from_tip_m: 0.100
  housing_m: [0.058, 0.043, 0.026]   # G-Link body: along the arm, vertical, across
  mount_offset_m: 0.0145             # centre of mass from the neutral axis
joint_stiffness_nm_per_rad: 16000    # the rig's harmonic drive (one rig per sweep)
drive:                               # the rig's servo and gearbox, as in the paper's arm files
  gear_ratio: 100
  max_output_torque_nm: 108
  vcm_rpm: 3000
  vc_full_scale_v: 10
  speed_loop_bandwidth_hz: 50
  speed_loop_integral_ratio: 4
  speed_loop_rate_hz: 4000
  rated_torque_nm: 0.64
  max_torque_nm: 1.9
  rated_speed_rpm: 3000
  max_speed_rpm: 4500
  rotor_inertia_kgm2: 0.26e-4
damping: {rayleigh_alpha_per_s: 0.00171, rayleigh_beta_s: 0.00085}
model: {n_modes: 3, n_elements: 24}
