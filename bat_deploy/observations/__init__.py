"""Observation terms (small pure functions), the per-tick context they read, and the builder that
stacks them with per-term scale, clip and history into a policy's input vector."""
