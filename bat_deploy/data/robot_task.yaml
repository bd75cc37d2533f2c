# yaml-language-server: $schema=../../docs/schemas/task.schema.json
schema: bat-deploy/task@1
# The default task on the real robot (bat-deploy --robot g1 without --task): stand in place for up to
# 10 minutes. Nothing walks or dances by itself: the operator walks the robot with the left stick (vx, vy)
# and turns it with the right stick, and stops it with select (or L1+R1 for the e-stop). Give --task FILE
# (or --task demo for the simulation demo) for a scripted run.
name: stand-and-steer
segments:
  - {name: stand, kind: stand, duration_s: 600}
