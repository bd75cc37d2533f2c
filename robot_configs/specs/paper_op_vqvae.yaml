schema: bat-deploy/controller-spec@1
# The option model of the BAT paper's switcher: an Op-VQ-VAE encoder over a window of reference-motion
# frames, its codebook (nearest-entry quantisation inside the graph) and the option head p_phi(c | z).
# Window: the last 16 reference frames, oldest first (causal: what the runtime has seen of the motion);
# a frame = [root height, roll, pitch, root linear velocity (heading frame), yaw rate, 29 joint
# positions] = 36 values -> 576. The window normalisation (x - mu) / sigma is folded into the graph.
# Outputs: 4 codebook indices per window (float32 holding integers) and the option head's 2 logits.
name: paper_op_vqvae
reference: switcher
control_dt_s: 0.02          # trained at 50 Hz: the bundle must run it at this period
inputs:
  - {name: motion_window, shape: [1, 576], source: obs}
outputs:
  tokens: [1, 4]
  option_logits: [1, 2]
observation:
  groups:
    - name: window
      history: 16
      order: oldest_first
      terms:
        - {name: height, fn: ref_base_height}
        - {name: roll_pitch, fn: ref_roll_pitch}
        - {name: lin_vel, fn: ref_lin_vel_b}
        - {name: yaw_rate, fn: ref_yaw_rate}
        - {name: q_ref, fn: ref_joint_pos}
