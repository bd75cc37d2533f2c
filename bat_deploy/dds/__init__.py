"""Unitree G1 over DDS: wire-exact unitree_hg types, CRC, fast codecs, the wireless remote, CycloneDDS
configuration and the robot backend."""
