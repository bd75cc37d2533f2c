schema: bat-deploy/controller-spec@1
# holosoma-inference G1 29-DoF whole-body dance tracker (PPO), 154-d input + motion time step. The dance
# clip is baked into the graph: given time_step it also returns the reference joint_pos/joint_vel and
# the reference root pose, which feed the next tick's observation (one-frame lag, as in training).
# Terms in holosoma's alphabetical order, written out.
name: holosoma_wbt_dance
reference: motion
control_dt_s: 0.02          # trained at 50 Hz: the bundle must run it at this period
inputs:
  - {name: obs, shape: [1, 154], source: obs}
  - {name: time_step, shape: [1, 1], source: time_step}
outputs:
  actions: [1, 29]
  joint_pos: [1, 29]
  joint_vel: [1, 29]
  ref_pos_xyz: [1, 3]
  ref_quat_xyzw: [1, 4]
observation:
  groups:
    - name: actor_obs
      history: 1
      terms:
        - {name: actions, fn: last_action}            # 0:29
        - {name: base_ang_vel, fn: base_ang_vel}      # 29:32
        - {name: dof_pos, fn: dof_pos}                # 32:61   q - default
        - {name: dof_vel, fn: dof_vel}                # 61:90
        - {name: motion_command, fn: motion_command}  # 90:148  previous reference joint_pos + joint_vel
        - {name: motion_ref_ori_b, fn: motion_ref_ori_b}  # 148:154
action:
  output: actions
  dim: 29
  # 0.25 * effort_limit / kp per joint (the file carries no action_scale metadata)
  scale: [0.547546, 0.350661, 0.547546, 0.350661, 0.438577, 0.438577, 0.547546, 0.350661, 0.547546, 0.350661, 0.438577, 0.438577, 0.547546, 0.438577, 0.438577, 0.438577, 0.438577, 0.438577, 0.438577, 0.438577, 0.074501, 0.074501, 0.438577, 0.438577, 0.438577, 0.438577, 0.438577, 0.074501, 0.074501]
  clip: 100.0
  offset: default_pose
