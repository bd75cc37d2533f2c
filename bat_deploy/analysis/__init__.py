"""After a run: the summary, the report and its plots, and the robot-vs-simulation comparison."""
