"""Options that pair ``bat-deploy --robot g1`` with simulators other than ``bat-sim`` (Unitree's unitree_mujoco).

Each is explicit, off by default, and announced with a loud warning at start-up (docs/unitree-tools.md):

* ``--lowstate-crc off``: accept lowstate whatever its CRC. Unitree's Python simulator leaves the crc field 0,
  so every sample would be rejected. On the robot this would let a corrupted sample reach the policy.
* ``--lowcmd-hz HZ``: republish the newest lowcmd at HZ from a thread (``G1DdsBackend(republish_hz=...)``).
  Unitree's simulators compute the PD torque only when a lowcmd arrives and hold that torque until the next
  one; at the 50 Hz control rate a stiff PD held for 20 ms goes unstable. Use the simulator's physics rate
  (200 for unitree_mujoco's Python simulator, 500 as Unitree's examples for the C++ one).
  Costs the loop timing on a 2-core PC (see ``bat_deploy.backends.dds.g1_backend``); the robot does not need it.

``mode_machine = 0`` and a tick that stays 0 (both from Unitree's Python simulator) need no option: the
runtime echoes the ``mode_machine`` it reads and judges freshness by receive time; ``bat-deploy check``
explains both findings.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from bat_deploy.core.errors import BatDeployError

LOWCMD_HZ_RANGE = (50.0, 1000.0)
"""Accepted ``--lowcmd-hz`` (Hz): at least the control rate, at most the robot's 1 kHz motor bus."""


def add_lowstate_crc_option(p: argparse.ArgumentParser) -> None:
    """``--lowstate-crc on|off`` (``bat-deploy --robot g1`` and ``bat-deploy check --interface``)."""
    p.add_argument("--lowstate-crc", choices=["on", "off"], default="on",
                   help="robot: 'off' accepts lowstate whatever its CRC - for Unitree's Python simulator, which "
                        "sends crc = 0; never on the robot (default on)")


def add_pairing_options(p: argparse.ArgumentParser) -> None:
    """The simulator-pairing options of a run (see the module docstring)."""
    add_lowstate_crc_option(p)
    p.add_argument("--lowcmd-hz", type=float, default=None, metavar="HZ",
                   help="robot: republish the newest lowcmd at HZ (the simulator's physics rate: 200 for "
                        "unitree_mujoco's Python simulator) for simulators that hold the PD torque between "
                        "commands; default: one lowcmd per 50 Hz tick")


def pairing_backend_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``G1DdsBackend`` keyword arguments of the pairing options; BatDeployError (exit 2) on a bad value."""
    hz = getattr(args, "lowcmd_hz", None)
    lo, hi = LOWCMD_HZ_RANGE
    if hz is not None and not lo <= hz <= hi:
        raise BatDeployError(f"--lowcmd-hz is {hz:g}; expected a rate from {lo:g} to {hi:g} Hz (500 for "
                             "unitree_mujoco), or leave it out on the robot")
    return {"lowstate_crc": getattr(args, "lowstate_crc", "on") == "on", "republish_hz": hz}


def refuse_outside_robot(args: argparse.Namespace) -> None:
    """The pairing options are for ``--robot g1``: refuse them with ``--sim`` instead of ignoring them."""
    if args.sim and (args.lowstate_crc != "on" or args.lowcmd_hz is not None):
        raise BatDeployError("--lowstate-crc and --lowcmd-hz apply to --robot g1 (a DDS link); --sim mujoco "
                             "runs MuJoCo in-process")


def warn_pairing(kwargs: dict[str, Any], interface: str, say: Callable[[str], None] | None = None) -> list[str]:
    """Print one loud warning per active pairing option (stderr by default); returns the lines."""
    say = say or (lambda msg: print(msg, file=sys.stderr, flush=True))
    lines = []
    robot_nic = interface != "lo"
    if not kwargs["lowstate_crc"]:
        lines.append("WARNING: --lowstate-crc off: lowstate samples are used WITHOUT checking their CRC (for a "
                     "simulator that sends crc = 0, such as unitree_mujoco's Python simulator)."
                     + (f" This is {interface!r}, not lo: on the robot a corrupted sample would reach the "
                        "policy. Remove the option for the robot." if robot_nic else ""))
    if kwargs["republish_hz"] is not None:
        lines.append(f"WARNING: --lowcmd-hz {kwargs['republish_hz']:g}: a thread republishes the newest lowcmd at "
                     f"{kwargs['republish_hz']:g} Hz (for simulators that hold the PD torque between commands); it "
                     "competes with the 50 Hz loop for the CPU. The robot does not need it.")
    for line in lines:
        say("!" * 100)
        say(line)
    if lines:
        say("!" * 100)
    return lines
