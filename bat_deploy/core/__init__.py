"""What every part of the runtime shares: robot state and command, the backend protocol, errors, the tick
record, controller specs, the robot-agnostic joint table, and the slot/mode/fault enums."""
