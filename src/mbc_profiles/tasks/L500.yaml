# The paper's task for the L = 500 mm arm (SPEC §3, the design-of-experiments table).
# Every field, its unit and its range: docs/ARM_AND_TASK_FILES.md.
task_file_version: 1
arm: L500
theta_m_deg: 75
t_m_s: 1.5
t_r_s: 3.0
design_f1_hz: 4.173        # Table 2's simulated mode 1 (default: the arm model's own f1)
families:                  # run in this order; each the product of its grids, first outermost
  M1:
    r_z: [1, 2, 3]
    zeta: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    r_c: [0, 2]
  M2:
    r_n: {from: 0, to: 10, step: 0.5}
  M3:
    r_z: [1, 2, 3]
    zeta: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
reference: {family: M1, r_z: 1, zeta: 0.1}   # the worse r_c of these (SPEC §3)
