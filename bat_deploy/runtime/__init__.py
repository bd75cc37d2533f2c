"""The loop (one tick: :meth:`Runtime.step`), the task runner and the session that wires a run."""
