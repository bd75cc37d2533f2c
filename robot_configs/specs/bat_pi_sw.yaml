# yaml-language-server: $schema=../../docs/schemas/spec.schema.json
schema: bat-deploy/controller-spec@1
# The deployable BAT switching policy pi_sw: the paper's stacked proprioceptive observation WITHOUT the
# base linear velocity v_t (the G1 has no sensor for it; `paper_pi_sw` reads simulator ground truth).
# Deviation from the paper, stated: o_bar_t = [omega, g, q_ref, q, dq, c_prev, a_prev, p] = 127 values
# (130 - 3), five steps stacked NEWEST first ([o_t, ..., o_{t-4}]) -> 635; output: 2 logits (pi_D, pi_C).
# Every term is read from what the robot has: IMU gyro and quaternion, joint encoders, the tracker's
# reference, and the switcher's own state. The observation is built every control tick (50 Hz: the five
# steps span 0.1 s) and the graph is evaluated every decision period; the input normalisation is folded
# into the graph (trained by `python -m export.train`).
# q_ref is the runtime's motion context (the tracker's previous reference; during walk and stand segments
# the pose at the tracker's resting time step). p_t: dwell of the active controller / 5 s, stability gate
# open, progress through the current task segment.
name: bat_pi_sw
reference: switcher
inputs:
  - {name: obs, shape: [1, 635], source: obs}
outputs:
  logits: [1, 2]
observation:
  groups:
    - name: o_bar
      history: 5
      order: newest_first
      terms:
        - {name: omega, fn: base_ang_vel}      # 3
        - {name: gravity, fn: projected_gravity}  # 3
        - {name: q_ref, fn: ref_joint_pos}     # 29
        - {name: q, fn: dof_pos}               # 29
        - {name: dq, fn: dof_vel}              # 29
        - {name: c_prev, fn: prev_selection}   # 2
        - {name: a_prev, fn: executed_action}  # 29
        - {name: p, fn: policy_state}          # 3
