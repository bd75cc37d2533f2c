schema: bat-deploy/controller-spec@1
# The BAT paper's switching policy pi_sw: per-step o_bar_t of 130 values, five steps stacked NEWEST
# first ([o_t, ..., o_{t-4}]) -> 650; output: 2 logits (pi_D, pi_C).
# v_t (base linear velocity) has no sensor on the G1: it is simulator ground truth, so this layout is
# flagged as unavailable on the robot by `bat-deploy check --robot g1`.
# p_t ("policy state") is this project's reading: dwell of the active controller / 5 s, stability gate
# open, progress through the current task segment.
name: paper_pi_sw
reference: switcher
control_dt_s: 0.02          # trained at 50 Hz: the bundle must run it at this period
inputs:
  - {name: obs, shape: [1, 650], source: obs}
outputs:
  logits: [1, 2]
observation:
  groups:
    - name: o_bar
      history: 5
      order: newest_first
      terms:
        - {name: v, fn: base_lin_vel}          # 3 (sim only)
        - {name: omega, fn: base_ang_vel}      # 3
        - {name: gravity, fn: projected_gravity}  # 3
        - {name: q_ref, fn: ref_joint_pos}     # 29
        - {name: q, fn: dof_pos}               # 29
        - {name: dq, fn: dof_vel}              # 29
        - {name: c_prev, fn: prev_selection}   # 2
        - {name: a_prev, fn: executed_action}  # 29
        - {name: p, fn: policy_state}          # 3
