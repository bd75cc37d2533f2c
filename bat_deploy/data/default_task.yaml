# yaml-language-server: $schema=../../docs/schemas/task.schema.json
schema: bat-deploy/task@1
# The default sim2sim demo (~49 s): stand, walk forward, stand, one dance phrase with the agile
# tracker, then back to the stable controller at a safe moment and stand.
name: default-demo
segments:
  - {name: stand, kind: stand, duration_s: 4}
  - {name: walk, kind: walk, duration_s: 10, vx: 0.5, vy: 0.0, yaw_rate: 0.0}
  - {name: settle, kind: stand, duration_s: 4}
  - {name: dance, kind: dance, frames: [0, 1250]}
  - {name: recover, kind: stand, duration_s: 6}
