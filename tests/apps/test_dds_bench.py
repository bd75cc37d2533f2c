"""bat-deploy bench's G1 DDS figures: every key is measured and printed (figures, not assertions on speed)."""

from __future__ import annotations

import json
import math

from bat_deploy.apps.bench_dds import run_all

KEYS = ("codec_decode_us", "codec_encode_us", "idl_decode_us", "idl_encode_us", "dds_state_to_cmd_us")


def test_bench_reports_every_figure() -> None:
    figures = run_all(quick=True)
    print(json.dumps(figures, indent=1))
    for key in KEYS:
        p50, p99 = figures[key]["p50"], figures[key]["p99"]
        assert math.isfinite(p50) and 0 < p50 <= p99, (key, figures[key])
    scheme = figures["dds_publish_scheme"]
    assert scheme["republisher_hz"] > 100, "the republisher did not run"
    assert {"write_us", "tick_us_every_tick", "tick_us_republisher", "republisher_cpu_pct"} <= set(scheme)
