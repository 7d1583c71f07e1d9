# A task of your own for the example arm L420 (share/mbc_plant/examples/L420.yaml):
# 60 deg in 1 s, profiles designed at the arm model's own mode 1 (no design_f1_hz).
# Every field, its unit and its range: docs/ARM_AND_TASK_FILES.md.
task_file_version: 1
arm: L420
theta_m_deg: 60
t_m_s: 1.0
t_r_s: 1.0                 # residual window (the paper's tasks: 3 s)
families:                  # run in this order; each the product of its grids, first outermost
  M1:                      # the reference trial (r_z 1, zeta 0.1) at both r_c
    r_z: [1]
    zeta: [0.1]
    r_c: [0, 2]
  M2:
    r_n: [1, 2]
reference: {family: M1, r_z: 1, zeta: 0.1}
