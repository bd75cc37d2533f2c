"""The run in Foxglove with its well-known schemas: a 3D G1 (the MJCF's geoms as a scene, every body's pose
from forward kinematics of the measured state, the tracker's reference as a ghost), joint states with
names, events and faults as logs, the switcher's decisions. Live over Foxglove's WebSocket protocol and as
a Foxglove MCAP file; see ``docs/foxglove.md``."""
