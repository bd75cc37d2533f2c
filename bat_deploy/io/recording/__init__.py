"""Run recording: the crash-safe MCAP recorder and its reader."""
