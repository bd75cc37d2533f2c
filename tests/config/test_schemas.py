"""The declarative schemas are the single source of validation and of the published JSON Schemas: the files
in docs/schemas are current, an independent JSON Schema validator accepts every shipped task, bundle, suite
and spec file and rejects broken ones, and unknown keys name the allowed keys and the nearest one."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from bat_deploy.apps.schemas import json_schema, schemas
from bat_deploy.config.tasks import parse_task
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import load_yaml

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = {
    "task": [ROOT / "bat_deploy/data/default_task.yaml", ROOT / "bat_deploy/data/robot_task.yaml"],
    "bundle": [ROOT / "bat_deploy/data/default_bundle.yaml"],
    "suite": sorted((ROOT / "sim2sim/suites").glob("*.yaml")),
    "spec": sorted((ROOT / "robot_configs/specs").glob("*.yaml")),
}


def test_published_schemas_are_current() -> None:
    for name in schemas():
        path = ROOT / "docs/schemas" / f"{name}.schema.json"
        assert json.loads(path.read_text()) == json_schema(name), (
            f"{path} is stale: run python -m bat_deploy.apps.schemas docs/schemas")


@pytest.mark.parametrize("kind", sorted(SHIPPED))
def test_every_shipped_file_validates_and_points_editors_at_its_schema(kind: str) -> None:
    validator = jsonschema.Draft202012Validator(json_schema(kind))
    assert SHIPPED[kind]
    for path in SHIPPED[kind]:
        validator.validate(load_yaml(path))
        first = path.read_text().splitlines()[0]
        assert first == f"# yaml-language-server: $schema=../../docs/schemas/{kind}.schema.json", path


BROKEN = [
    ("task", {"segments": [{"kind": "stand", "duration_s": 2, "vx": 0.3}]}),      # vx on a stand
    ("task", {"segments": [{"kind": "dance", "frames": [0, 100], "duration_s": 3}]}),  # duration on a dance
    ("task", {"segmnts": [{"kind": "stand", "duration_s": 1}]}),                 # typo at the top level
    ("task", {"segments": [{"kind": "walk", "duration_s": 2, "vx": 3.0}]}),       # out of range
    ("task", {"segments": [{"kind": "jump", "duration_s": 2}]}),                  # unknown kind
    ("task", {"segments": []}),
    ("bundle", {"schema": "bat-deploy/bundle@1", "controllers": {}, "control_dt": 0.5}),
    ("bundle", {"schema": "bat-deploy/bundle@1", "controllers": {"pi_d": {"onnx": {"path": "a.onnx"}}},
                "contorl_dt": 0.02}),
    ("suite", {"schema": "bat-eval/suite@1", "sequences": [{"segments": [{"kind": "stand", "duration_s": 1}],
                                                            "pushes": [{"segment": 0, "force_n": [1, 2]}]}]}),
    ("spec", {"name": "x", "reference": "velocity", "inputs": [], "outputs": {}, "observation": {}, "actoin": {}}),
]


@pytest.mark.parametrize(("kind", "doc"), BROKEN)
def test_broken_files_are_rejected_by_both_validators(kind: str, doc: dict) -> None:
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.Draft202012Validator(json_schema(kind)).validate(doc)
    with pytest.raises(ConfigError):
        schemas()[kind].validate(doc, f"broken.{kind}.yaml")


@pytest.mark.parametrize(("doc", "field", "words"), [
    ({"segments": [{"kind": "stand", "duration_s": 2, "vx": 0.3}]}, "segments[0].vx",
     ["not a key of a stand segment", "allowed: kind, name, duration_s"]),
    ({"segments": [{"kind": "dance", "frames": [0, 10], "duration_s": 1}]}, "segments[0].duration_s",
     ["not a key of a dance segment", "allowed: kind, name, motion, frames, blend_s"]),
    ({"segmnts": []}, "segmnts", ["did you mean 'segments'?"]),
    ({"segments": [{"kind": "walk", "duration": 2}]}, "segments[0].duration", ["did you mean 'duration_s'?"]),
])
def test_unknown_keys_list_the_allowed_ones_and_the_nearest(doc: dict, field: str, words: list[str]) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_task(doc, "my_task.yaml")
    assert exc.value.field == field and str(exc.value).startswith("my_task.yaml")
    for w in words:
        assert w in exc.value.problem
