"""A recorded run (the compact ``run.mcap``) as a Foxglove MCAP with the well-known schemas, after the fact:
``bat-deploy report RUN --foxglove`` writes ``<run>/foxglove.mcap`` for any run, recorded live or not."""

from __future__ import annotations

from pathlib import Path

import foxglove

from bat_deploy.core.joints import JointTable
from bat_deploy.io.foxglove.publisher import FoxglovePublisher
from bat_deploy.io.foxglove.sink import SCENE_PERIOD_S
from bat_deploy.io.recording.reader import RunData


def write_foxglove_record(run: RunData, joints: JointTable, mjcf_path: str | Path, out: str | Path,
                          decimation: int = 2) -> Path:
    """Write ``out``: the run's ticks (every ``decimation``-th) and events, in time order."""
    ctx = foxglove.Context()
    pub = FoxglovePublisher(joints, mjcf_path, ctx)
    writer = foxglove.open_mcap(str(out), allow_overwrite=True, context=ctx)
    try:
        events = sorted(run.events + run.decisions, key=lambda e: float(e.get("t", 0.0)))
        k = 0
        next_scene = float("-inf")
        for rec in run.ticks[:: max(1, decimation)]:
            t = float(rec["t"])
            while k < len(events) and float(events[k].get("t", 0.0)) <= t:
                pub.publish_event(events[k])
                k += 1
            if t >= next_scene:
                pub.publish_scene(t)
                next_scene = t + SCENE_PERIOD_S
            pub.publish_tick(rec)
        for e in events[k:]:
            pub.publish_event(e)
    finally:
        writer.close()
    return Path(out)


__all__ = ["write_foxglove_record"]
