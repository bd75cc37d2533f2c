schema: bat-deploy/controller-spec@1
# holosoma-inference G1 29-DoF velocity-commanded locomotion (FastSAC / PPO loco files), 100-d input.
# holosoma concatenates its terms in ALPHABETICAL order of their names; here that order is written out.
name: holosoma_loco
reference: velocity
control_dt_s: 0.02          # trained at 50 Hz: the bundle must run it at this period
phase_period_s: 1.0          # gait phase advances 2*pi per second
inputs:
  - {name: actor_obs, shape: [1, 100], source: obs}
outputs:
  action: [1, 29]
observation:
  groups:
    - name: actor_obs
      history: 1
      terms:
        - {name: actions, fn: last_action}                 # 0:29   raw previous action (clipped +-100)
        - {name: base_ang_vel, fn: base_ang_vel, scale: 0.25}   # 29:32
        - {name: command_ang_vel, fn: command_ang_vel}     # 32
        - {name: command_lin_vel, fn: command_lin_vel}     # 33:35
        - {name: cos_phase, fn: cos_phase}                 # 35:37
        - {name: dof_pos, fn: dof_pos}                     # 37:66  q - default
        - {name: dof_vel, fn: dof_vel, scale: 0.05}        # 66:95
        - {name: projected_gravity, fn: projected_gravity} # 95:98
        - {name: sin_phase, fn: sin_phase}                 # 98:100
action:
  output: action
  dim: 29
  scale: 0.25
  clip: 100.0
  offset: default_pose
