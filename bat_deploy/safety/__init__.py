"""The operator state machine (PASSIVE -> RAMP -> HOLD -> RUN -> DAMP) and the fault checks that latch DAMP."""
