"""Files a user writes or ships, loaded and validated at the edge: bundles (with their contracts and check
steps) and tasks."""
