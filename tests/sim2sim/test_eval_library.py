"""The default pair with its dance taken from a motion library (``bat-export motions --from-graph``) gives
the held-out evaluation exactly the results of the baked clip; suites may name the library's motions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.core.errors import ConfigError
from export.cli import main as bat_export
from sim2sim.eval.metrics import run_metrics
from sim2sim.eval.reference import clip_reference
from sim2sim.eval.runner import run_sequence
from sim2sim.eval.suite import load_suite

pytest.importorskip("holosoma_inference")


@pytest.fixture(scope="module")
def library_bundle(tmp_path_factory):
    out = tmp_path_factory.mktemp("lib") / "default_with_library"
    assert bat_export(["motions", "--from-graph", "--out", str(out)]) == 0
    return out


def test_library_dance_equals_the_graph_clip(library_bundle):
    lib = load_bundle(library_bundle).motions
    clip = clip_reference(load_bundle())
    assert lib is not None and lib.default == "dance" and lib["dance"].frames == clip.frames == 6574
    np.testing.assert_allclose(lib["dance"].joint_pos, clip.joint_pos, rtol=0, atol=1e-6)
    np.testing.assert_allclose(lib["dance"].joint_vel, clip.joint_vel, rtol=0, atol=1e-6)


@pytest.mark.parametrize("index", [0, 2])  # heldout-002 plays two phrases back to back
def test_heldout_results_are_the_same_from_the_library(library_bundle, index):
    suite = load_suite("heldout")
    seq = suite.sequences[index]
    assert sum(s.frames is not None for s in seq.task.segments) >= 2
    runs = [run_sequence(seq, "schedule", clock=suite.clock, bundle_path=b) for b in (None, str(library_bundle))]
    baked, library = (run_metrics(r, suite.success) for r in runs)
    np.testing.assert_array_equal(runs[0].arrays["q_ref"], runs[1].arrays["q_ref"])
    np.testing.assert_array_equal(runs[0].arrays["q"], runs[1].arrays["q"])
    assert json.dumps(baked, sort_keys=True) == json.dumps(library, sort_keys=True)  # NaN-aware equality


def test_suites_name_motions_of_the_bundle(library_bundle, tmp_path):
    from sim2sim.eval.cli import _suite_motions

    motions = _suite_motions(str(library_bundle))
    doc = ("schema: bat-eval/suite@1\nsequences:\n  - name: s0\n    segments:\n"
           "      - {kind: dance, motion: dance, frames: [100, 200]}\n")
    (tmp_path / "ok.yaml").write_text(doc)
    assert load_suite(str(tmp_path / "ok.yaml"), motions=motions).sequences[0].task.segments[0].motion == "dance"
    (tmp_path / "bad.yaml").write_text(doc.replace("motion: dance", "motion: salsa"))
    with pytest.raises(ConfigError) as exc:
        load_suite(str(tmp_path / "bad.yaml"), motions=motions)
    assert exc.value.field == "sequences[0].segments[0].motion" and "dance" in exc.value.problem
    with pytest.raises(ConfigError, match="no motion library"):
        load_suite(str(tmp_path / "ok.yaml"), motions=_suite_motions(None))
