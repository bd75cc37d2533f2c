"""What ``bat-deploy --robot g1`` adds around the shared session: the G1 DDS backend on the chosen NIC
and the G1 wireless remote (decoded from lowstate) as an operator source. The keyboard and the zenoh link
come from ``bat_deploy.operators.stack``, as in simulation. Nothing starts until the operator presses *start*
(then *A* to run); *select* damps (a second *select* exits), *B* resets; L1+R1 is the latched e-stop
(mapping in ``bat_deploy.operators.remote``).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bat_deploy.config.bundle import Bundle
from bat_deploy.core.errors import BatDeployError


def robot_backend_and_operators(args: argparse.Namespace, bundle: Bundle) -> tuple[Any, list[Any]]:
    """(backend, operator sources) for a G1 run from the CLI arguments: the DDS backend and the wireless
    remote. The keyboard and the zenoh link come from ``bat_deploy.operators.stack`` like in simulation."""
    if not args.interface:
        raise BatDeployError("--robot g1 needs --interface: the NIC wired to the robot (e.g. eth0), or lo for "
                             "the DDS simulator (bat-sim)")
    from bat_deploy.apps.pairing import pairing_backend_kwargs, warn_pairing
    from bat_deploy.backends.dds.g1_backend import G1DdsBackend
    from bat_deploy.operators.remote import RemoteOperator

    domain = args.domain if args.domain is not None else (1 if args.interface == "lo" else 0)
    pairing = pairing_backend_kwargs(args)
    warn_pairing(pairing, args.interface)
    backend = G1DdsBackend(args.interface, domain, bundle.robot, release_sport_mode=args.release_sport_mode,
                           **pairing)
    print(f"bat-deploy: G1 on {args.interface} (DDS domain {domain}). Remote: start = ramp to the default pose, "
          "A = run, select = damp (a second select exits), B = reset, L1+R1 = e-stop.", file=sys.stderr)
    return backend, [RemoteOperator()]
