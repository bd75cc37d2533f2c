"""A real peer for the interop tests: Unitree's C++ SDK (PyPI ``far-unitree-sdk``, libddsc 0.10.2) in its
own process, so its DDS stack never shares a process with cyclonedds 11.

Usage: ``python dds_unitree_peer.py {listen|talk} PORT_BASE SECONDS``; domain 0 on ``lo`` with
multicast off and the given port base (the SDK only takes domain 0). Prints one JSON object per line:

* ``listen``: a snapshot of ``read_low_state()`` and ``read_incoming_command()`` whenever either changes;
* ``talk``: publishes a lowstate (``publish_low_state``) and writes a lowcmd (``write_low_command``) at
  100 Hz, printing what it sent once at start;
* ``switcher``: answers the motion_switcher RPC as a robot would (``enable_motion_switcher_responder``).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import unitree_interface as ui

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
from bat_deploy.backends.dds.config import cyclonedds_xml

N = 29


def snapshot(robot: ui.UnitreeInterface) -> dict:
    s = robot.read_low_state()
    c = robot.read_incoming_command()
    return {
        "state": {"q": list(s.motor.q), "dq": list(s.motor.dq), "tau_est": list(s.motor.tau_est),
                  "quat": list(s.imu.quat), "omega": list(s.imu.omega), "accel": list(s.imu.accel),
                  "rpy": list(s.imu.rpy), "mode_machine": s.mode_machine},
        "cmd": {"q": list(c.q_target), "dq": list(c.dq_target), "kp": list(c.kp), "kd": list(c.kd),
                "tau": list(c.tau_ff)},
    }


def listen(robot: ui.UnitreeInterface, seconds: float) -> None:
    last = None
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        snap = snapshot(robot)
        if snap != last:
            print(json.dumps(snap), flush=True)
            last = snap
        time.sleep(0.005)


def talk(robot: ui.UnitreeInterface, seconds: float) -> None:
    state = ui.LowState(N)
    state.motor.q = [0.05 * i - 0.7 for i in range(N)]
    state.motor.dq = [0.5 - 0.03 * i for i in range(N)]
    state.motor.tau_est = [1.5 * i - 9.0 for i in range(N)]
    state.imu.quat = [0.9, 0.1, -0.2, 0.3]
    state.imu.omega = [0.25, -0.5, 1.0]
    state.imu.accel = [0.1, 0.2, 9.81]
    state.imu.rpy = [0.01, -0.02, 0.03]
    state.mode_machine = 5
    cmd = robot.create_zero_command()
    cmd.q_target = [0.02 * i - 0.3 for i in range(N)]
    cmd.dq_target = [0.1 - 0.01 * i for i in range(N)]
    cmd.kp = [40.0 + i for i in range(N)]
    cmd.kd = [1.0 + 0.1 * i for i in range(N)]
    cmd.tau_ff = [0.5 * i - 3.0 for i in range(N)]
    sent = {"state": {"q": state.motor.q, "dq": state.motor.dq, "tau_est": state.motor.tau_est,
                      "quat": state.imu.quat, "omega": state.imu.omega, "accel": state.imu.accel,
                      "mode_machine": 5},
            "cmd": {"q": cmd.q_target, "dq": cmd.dq_target, "kp": cmd.kp, "kd": cmd.kd, "tau": cmd.tau_ff}}
    print(json.dumps(sent), flush=True)
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        robot.publish_low_state(state)
        robot.write_low_command(cmd)
        time.sleep(0.01)


def switcher(robot: ui.UnitreeInterface, seconds: float) -> None:
    robot.enable_motion_switcher_responder()
    print(json.dumps({"ready": True}), flush=True)
    time.sleep(seconds)


def main() -> None:
    mode, port_base, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    xml = cyclonedds_xml("lo", port_base)
    robot = ui.create_robot("lo", ui.RobotType.G1, ui.MessageType.HG, dds_config=xml)
    {"listen": listen, "talk": talk, "switcher": switcher}[mode](robot, seconds)


if __name__ == "__main__":
    main()
