"""The runtime's small vocabularies, each defined once: controller slots, operator modes and fault codes.

Each is an :class:`~enum.IntEnum` whose value is what the tick record stores (``TickRecord['active']``,
``['mode']``, ``['fault']``) and whose :attr:`label` is what a user reads (telemetry, summaries, the record).
"""

from __future__ import annotations

from enum import IntEnum


class Slot(IntEnum):
    """Controller slots: the robust decoupled policy pi_D and the agile coupled tracker pi_C."""

    STABLE = 0
    AGILE = 1

    @property
    def label(self) -> str:
        """Bundle key of the slot: ``"pi_d"`` or ``"pi_c"``."""
        return SLOTS[self]


SLOTS: tuple[str, ...] = ("pi_d", "pi_c")
"""Slot labels indexed by :class:`Slot` (the bundle's ``controllers:`` keys)."""


class Mode(IntEnum):
    """Operator state-machine modes (see :mod:`bat_deploy.safety`)."""

    PASSIVE = 0
    RAMP = 1
    HOLD = 2
    RUN = 3
    DAMP = 4


MODES: tuple[str, ...] = tuple(m.name for m in Mode)
"""Mode names indexed by :class:`Mode`."""


class Fault(IntEnum):
    """Why the state machine latched DAMP (0 = none). :attr:`label` is the name used everywhere."""

    NONE = 0
    STALE_STATE = 1
    NON_FINITE_STATE = 2
    NON_FINITE_ACTION = 3
    EXCESSIVE_TILT = 4
    JOINT_OUT_OF_LIMITS = 5
    PERSISTENT_OVERRUNS = 6
    OPERATOR_ESTOP = 7
    OPERATOR_STOP = 8
    FALL_DETECTED = 10
    INFERENCE_ERROR = 11
    JOINT_SPEED_EXCESSIVE = 12
    OTHER_LOWCMD_WRITER = 13
    OTHER_LOWSTATE_SOURCE = 14
    ROBOT_TICK_FROZEN = 15
    BAD_CRC_RATE = 16
    LOOP_STALLED = 17

    @property
    def label(self) -> str:
        """Snake-case name, e.g. ``"stale_state"`` (``"none"`` for no fault)."""
        return self.name.lower()


FAULTS: dict[int, str] = {f.value: f.label for f in Fault}
"""Fault labels by code (``TickRecord['fault']``)."""

FAULT_CODE: dict[str, int] = {f.label: f.value for f in Fault}
"""Fault codes by label."""


__all__ = ["FAULTS", "FAULT_CODE", "MODES", "SLOTS", "Fault", "Mode", "Slot"]
