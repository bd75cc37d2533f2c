schema: bat-deploy/controller-spec@1
# The BAT paper's decoupled whole-body policy pi_D (FALCON-style): per-step h_t of 115 values,
# five steps stacked oldest first -> 575. Output: 29-DoF action, q* = q_init + 0.25 u.
# Joint positions are relative to the default pose.
name: paper_pi_d
reference: velocity
control_dt_s: 0.02          # trained at 50 Hz: the bundle must run it at this period
inputs:
  - {name: obs, shape: [1, 575], source: obs}
outputs:
  action: [1, 29]
observation:
  groups:
    - name: h
      history: 5
      order: oldest_first
      terms:
        - {name: a_prev, fn: last_action}                  # 29
        - {name: omega, fn: base_ang_vel}                  # 3
        - {name: yaw_rate_ref, fn: command_ang_vel}        # 1
        - {name: height_ref, fn: command_base_height}      # 1
        - {name: vxy_ref, fn: command_lin_vel}             # 2
        - {name: stand, fn: command_stand}                 # 1
        - {name: waist_ref, fn: command_waist}             # 3
        - {name: q, fn: dof_pos}                           # 29
        - {name: dq, fn: dof_vel}                          # 29
        - {name: gravity, fn: projected_gravity}           # 3
        - {name: upper_ref, fn: command_upper_body}        # 14
action:
  output: action
  dim: 29
  scale: 0.25
  offset: default_pose
