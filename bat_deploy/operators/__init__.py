"""Operator input: the per-tick request, every source (G1 remote, keyboard, zenoh commands, scripted
operators for simulation) and the stack that merges them."""
