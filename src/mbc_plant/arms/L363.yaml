# The paper's L = 363 mm arm (SPEC §2, Tables 1 and 2) on the rig's drive (SPEC §1).
# Every field, its unit and its range: docs/ARM_AND_TASK_FILES.md.
arm_file_version: 1
name: L363
length_m: 0.363
section: {width_m: 0.020, thickness_m: 0.003}   # 20 mm vertical x 3 mm in the plane of motion
materials:
  epoxy_glass:            # Table 1 (YAML 1.1 needs the exponent's sign: 40.51e+9)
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
plies:                    # [0/90/0/0/90/0], one face to the other through the 3 mm
  - {material: epoxy_glass, angle_deg: 0, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 90, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 0, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 0, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 90, thickness_m: 0.0005}
  - {material: epoxy_glass, angle_deg: 0, thickness_m: 0.0005}
sensor:
  mass_kg: 0.054
  distance_from_tip_m: 0.040
  housing_m: [0.058, 0.043, 0.026]   # G-Link body: along the arm, vertical, across
  mount_offset_m: 0.0145             # centre of mass from the neutral axis
joint_stiffness_nm_per_rad: 16000    # harmonic drive K3 at the output
drive:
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
calibration: {mode1_target_hz: 6.850}   # model updating to Table 2's measured mode 1
published_frequencies_hz:               # Table 2, for the modal comparison
  simulated: [6.839, 45.804, 82.004]
  measured: [6.850, 46.920, 84.307]
