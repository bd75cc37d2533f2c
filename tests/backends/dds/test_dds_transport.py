"""The raw-bytes fast path rests on one assumption about cyclonedds 11.0's C layer: ``ddspy_take`` hands
out, and ``ddspy_write`` takes, exactly the XCDR1 sample (4-byte header + fixed payload) that the IDL
serializer produces. These fail loudly if a cyclonedds update changes that."""

from __future__ import annotations

import time

from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from bat_deploy.backends.dds.codec import LOWSTATE_SAMPLE_BYTES
from bat_deploy.backends.dds.config import private_port_base
from bat_deploy.backends.dds.transport import RawReader, RawWriter, close_participant, open_participant, reader_qos
from bat_deploy.backends.dds.unitree_hg import TOPIC_LOWSTATE, LowState_, MotorState_

PORT_BASE = private_port_base()  # parallel runs never discover each other
DOMAIN = 6


def sample() -> LowState_:
    msg = LowState_(tick=4242, mode_machine=5)
    msg.motor_state[7] = MotorState_(mode=1, q=0.75, dq=-1.5, tau_est=3.25)
    msg.wireless_remote[2] = 4
    return msg


def wait_take(take, timeout_s: float = 3.0) -> list:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        got = take()
        if got:
            return got
        time.sleep(0.01)
    return []


def test_ddspy_take_gives_the_serialized_sample() -> None:
    p = open_participant("lo", DOMAIN, PORT_BASE)
    try:
        raw_reader = RawReader(p, TOPIC_LOWSTATE, LowState_, depth=4)
        writer = DataWriter(p, Topic(p, TOPIC_LOWSTATE, LowState_))
        msg = sample()
        writer.write(msg)  # the IDL path
        got = wait_take(raw_reader.take)
        assert got == [msg.serialize()]
        assert len(got[0]) == LOWSTATE_SAMPLE_BYTES and got[0][:4] == b"\x00\x01\x00\x00"
    finally:
        close_participant(p)


def test_ddspy_write_bytes_arrive_as_the_idl_object() -> None:
    p = open_participant("lo", DOMAIN, PORT_BASE)
    try:
        reader = DataReader(p, Topic(p, TOPIC_LOWSTATE, LowState_), reader_qos(4))
        RawWriter(p, TOPIC_LOWSTATE, LowState_).write(sample().serialize())
        got = wait_take(lambda: reader.take(4))
        assert len(got) == 1
        g = got[0]
        assert (g.tick, g.mode_machine, g.motor_state[7].q, g.motor_state[7].tau_est) == (4242, 5, 0.75, 3.25)
    finally:
        close_participant(p)
