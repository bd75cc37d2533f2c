"""What ``bat-deploy --robot g1`` adds around the shared session: the G1 DDS backend on the chosen NIC
and the operator's inputs (the G1 wireless remote in lowstate; the runtime terminal's keys when it is a
TTY). Nothing starts until the operator presses *start* (then *A* to run); *select* damps; L1+R1 is the
latched e-stop (mapping in ``bat_deploy.dds.remote``).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bat_deploy.bundle import Bundle
from bat_deploy.errors import BatDeployError


def robot_backend_and_operators(args: argparse.Namespace, bundle: Bundle) -> tuple[Any, list[Any], list[Any]]:
    """(backend, operator sources, extra sinks) for a G1 run from the CLI arguments."""
    if not args.interface:
        raise BatDeployError("--robot g1 needs --interface: the NIC wired to the robot (e.g. eth0), or lo for "
                             "the DDS simulator (bat-sim)")
    from bat_deploy.dds.g1_backend import G1DdsBackend
    from bat_deploy.dds.remote import RemoteOperator

    domain = args.domain if args.domain is not None else (1 if args.interface == "lo" else 0)
    backend = G1DdsBackend(args.interface, domain, bundle.robot, release_sport_mode=args.release_sport_mode)
    operators: list[Any] = [RemoteOperator()]
    sinks: list[Any] = []
    keyboard = _keyboard_operator()
    if keyboard is not None:
        operators.append(keyboard)
    print(f"bat-deploy: G1 on {args.interface} (DDS domain {domain}). Remote: start = ramp to the default pose, "
          "A = run, select = damp, L1+R1 = e-stop.", file=sys.stderr)
    return backend, operators, sinks


def _keyboard_operator() -> Any | None:
    """The runtime terminal's keys as an operator source, when stdin is a TTY (else None)."""
    if not sys.stdin.isatty():
        return None
    try:
        from bat_deploy.operator_input import KeyboardControl, OperatorInputs
    except ImportError:
        return None
    inputs = OperatorInputs()
    kb = KeyboardControl(inputs.source("keyboard"))
    if not kb.start():
        return None
    return _InputsOperator(inputs, kb)


class _InputsOperator:
    """Adapts merged operator inputs (keyboard, network) to the loop's OperatorSource."""

    def __init__(self, inputs: Any, keyboard: Any = None) -> None:
        self.inputs = inputs
        self.keyboard = keyboard

    def close(self) -> None:
        if self.keyboard is not None:
            self.keyboard.close()

    def poll(self, state: Any, mode: int, t: float, req: Any) -> None:
        r = self.inputs.poll()
        req.start |= r.start
        req.run |= r.run
        req.stop |= r.stop
        req.estop |= r.estop
        req.reset |= r.reset
