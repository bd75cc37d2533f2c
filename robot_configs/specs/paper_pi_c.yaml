schema: bat-deploy/controller-spec@1
# The BAT paper's coupled whole-body policy pi_C (GMT-style student with a causal reference window):
# o_t = [m_t (20 past reference frames x 30), h_t (74), h_{t-19:t} (20 x 74)] = 2154.
# A reference frame is [root height, roll, pitch, root linear velocity (heading frame), yaw rate,
# 23 joint positions]; h_t = [omega, roll/pitch, q, dq, a_prev] over the 23 DoF of a 23-DoF G1 (waist
# roll/pitch and wrist pitch/yaw excluded). Output: 23-DoF action remapped to 29 DoF with the
# default pose at the unmapped joints, q* = q_init + 0.25 u.
name: paper_pi_c
reference: motion
control_dt_s: 0.02          # trained at 50 Hz: the bundle must run it at this period
inputs:
  - {name: obs, shape: [1, 2154], source: obs}
outputs:
  action: [1, 23]
observation:
  groups:
    - name: motion_window
      history: 20
      order: oldest_first
      terms:
        - {name: height, fn: ref_base_height}
        - {name: roll_pitch, fn: ref_roll_pitch}
        - {name: lin_vel, fn: ref_lin_vel_b}
        - {name: yaw_rate, fn: ref_yaw_rate}
        - {name: q_ref, fn: ref_joint_pos, params: {joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]}}
    - name: proprio
      history: 1
      terms:
        - {name: omega, fn: base_ang_vel}
        - {name: roll_pitch, fn: roll_pitch}
        - {name: q, fn: dof_pos, params: {joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]}}
        - {name: dq, fn: dof_vel, params: {joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]}}
        - {name: a_prev, fn: last_action}
    - name: proprio_history
      history: 20
      order: oldest_first
      terms:
        - {name: omega, fn: base_ang_vel}
        - {name: roll_pitch, fn: roll_pitch}
        - {name: q, fn: dof_pos, params: {joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]}}
        - {name: dq, fn: dof_vel, params: {joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]}}
        - {name: a_prev, fn: last_action}
action:
  output: action
  dim: 23
  joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint, left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint, right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint]
  scale: 0.25
  offset: default_pose
