"""The unitree_hg types must keep Unitree's exact XTypes identity: a change here makes the robot's
Cyclone 0.10 stack ignore us (different type) or crash (TK_UINT8 from ``types.uint8``)."""

from __future__ import annotations

from importlib.metadata import version

import pytest

from bat_deploy.backends.dds.layout import flatten
from bat_deploy.backends.dds.unitree_hg import IMUState_, LowCmd_, LowState_, MotorCmd_, MotorState_

# Minimal type identifiers of Unitree's C++ SDK (unitree_sdk2, idlc from Cyclone 0.10), EK_MINIMAL hashes.
UNITREE_MINIMAL_IDS = {
    LowCmd_: "6569fc15f0d47aa8600b9e91fbbc",
    LowState_: "2f38296b52aa0230b92d378b1e39",
}
EK_MINIMAL = 0xF1


@pytest.mark.parametrize("idl_type", list(UNITREE_MINIMAL_IDS))
def test_minimal_type_id_is_unitrees(idl_type: type) -> None:
    type_id = idl_type.__idl__.get_type_info().minimal.typeid_with_size.type_id
    assert type_id.discriminator == EK_MINIMAL
    got = bytes(type_id.value).hex()
    assert got == UNITREE_MINIMAL_IDS[idl_type], (
        f"{idl_type.__name__} minimal type id changed to {got}: the G1 will not match this type "
        "(check that every uint8 is declared types.byte and the structs stay final)")


@pytest.mark.parametrize("idl_type", [MotorCmd_, LowCmd_, IMUState_, MotorState_, LowState_])
def test_dds_type_names(idl_type: type) -> None:
    assert idl_type.__idl__.idl_transformed_typename == f"unitree_hg::msg::dds_::{idl_type.__name__}"


def test_no_uint8_anywhere() -> None:
    for idl_type in (MotorCmd_, LowCmd_, IMUState_, MotorState_, LowState_):
        assert "uint8" not in str(idl_type.__annotations__)


def test_sizes_match_the_protocol_table() -> None:
    # (C size, XCDR1 payload size) from the verified protocol facts.
    expected = {MotorCmd_: (28, 28), LowCmd_: (1004, 1000), IMUState_: (56, 54), MotorState_: (56, 56),
                LowState_: (2092, 2088)}
    for idl_type, sizes in expected.items():
        layout = flatten(idl_type)
        assert (layout.c_size, layout.cdr_size) == sizes, idl_type.__name__
    assert len(LowCmd_().serialize()) == 4 + 1000
    assert len(LowState_().serialize()) == 4 + 2088


def test_c_offsets_match_the_protocol_table() -> None:
    cmd, st = flatten(LowCmd_), flatten(LowState_)
    cmd_paths = ("mode_pr", "mode_machine", "motor_cmd[0].mode", "motor_cmd[0].q", "motor_cmd[1].mode",
                 "reserve[0]", "crc")
    assert [cmd.leaf(p).c_offset for p in cmd_paths] == [0, 1, 4, 8, 32, 984, 1000]
    assert [st.leaf(p).c_offset for p in ("version[0]", "mode_pr", "mode_machine", "tick",
                                          "imu_state.quaternion[0]", "imu_state.temperature",
                                          "motor_state[0].mode", "motor_state[0].q",
                                          "motor_state[0].temperature[0]", "motor_state[0].vol",
                                          "motor_state[0].motorstate", "wireless_remote[0]", "reserve[0]",
                                          "crc")] == [0, 8, 9, 12, 16, 68, 72, 76, 92, 96, 108, 2032, 2072,
                                                      2088]


def test_cyclonedds_version_is_the_pinned_one() -> None:
    # The raw-bytes fast path relies on cyclonedds 11.0's _clayer (ddspy_take / ddspy_write): see facts §8.
    assert version("cyclonedds").startswith("11.0."), version("cyclonedds")
