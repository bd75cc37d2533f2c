"""The published JSON Schemas of the files users write (``docs/schemas/*.schema.json``), generated from the
declarative schemas that validate them, and the comment that points an editor at them.

Regenerate with ``python -m bat_deploy.apps.schemas docs/schemas`` (a test checks the files are current).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from bat_deploy.config.bundle import BUNDLE
from bat_deploy.config.tasks import TASK
from bat_deploy.core.schema import Schema
from bat_deploy.core.spec import SPEC
from sim2sim.eval.suite import SUITE

SCHEMA_URL = "https://bat-deploy.dev/schemas/{name}.schema.json"
"""``$id`` of each published schema."""
EDITOR_COMMENT = "# yaml-language-server: $schema={path}"
"""First line of a YAML file that makes VS Code's YAML extension check it against a schema."""

def schemas() -> dict[str, Schema]:
    """Published schema name -> its declarative schema."""
    return {"task": TASK, "bundle": BUNDLE, "spec": SPEC, "suite": SUITE}


def json_schema(name: str) -> dict[str, Any]:
    """The JSON Schema document of one file type."""
    return schemas()[name].json_schema(schema_id=SCHEMA_URL.format(name=name))


def write_schemas(folder: str | Path) -> list[Path]:
    """Write every ``<name>.schema.json`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name in schemas():
        path = folder / f"{name}.schema.json"
        path.write_text(json.dumps(json_schema(name), indent=1) + "\n")
        out.append(path)
    return out


if __name__ == "__main__":
    for p in write_schemas(sys.argv[1] if len(sys.argv) > 1 else "docs/schemas"):
        print(p)
