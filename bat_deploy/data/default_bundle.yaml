schema: bat-deploy/bundle@1
# The default controller pair: real public G1 policies from the PyPI package holosoma-inference,
# loaded from its installed files (never copied into this repo). `bat-export default-bundle --out DIR`
# writes a self-contained copy of this bundle (ONNX files included) to take to the robot PC.
name: holosoma-default
robot: g1_29dof
control_dt: 0.02
controllers:
  pi_d:
    role: stable
    onnx: {path: "package:holosoma_inference/models/loco/g1_29dof/fastsac_g1_29dof.onnx"}
    spec: holosoma_loco
    gains: from_metadata
  pi_c:
    role: agile
    onnx: {path: "package:holosoma_inference/models/wbt/ppo_g1_29dof_dancing.onnx"}
    spec: holosoma_wbt_dance
    gains: from_metadata
    clip_frames: 6574
switcher: null
