"""Non-blocking outputs of the loop: the tick ring, the in-memory trace, the MCAP record, zenoh telemetry."""
