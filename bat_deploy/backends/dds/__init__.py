"""Unitree G1 over DDS: wire-exact unitree_hg types, CRC, fast codecs, the wireless remote, the motion
switcher client, CycloneDDS configuration, the link check and the robot backend."""
