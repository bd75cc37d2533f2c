"""Files a bundle manifest names: where a reference resolves, and its SHA-256.

A reference is relative to the bundle folder, or ``package:<pkg>/<path>`` inside an installed package or,
for the pinned default pair, the per-user policy cache (:mod:`bat_deploy.config.policy_cache`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bat_deploy.config.policy_cache import package_root
from bat_deploy.config.policy_cache import sha256_file as sha256_of
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import load_yaml

MANIFEST_NAME = "bundle.yaml"
"""File name of a bundle's manifest inside its folder."""
DEFAULT_MANIFEST = Path(__file__).resolve().parents[1] / "data" / "default_bundle.yaml"
"""The embedded default bundle (the public G1 policy pair)."""


def resolve_file(ref: str, base: Path, src: Path, field: str) -> Path:
    """Resolve a manifest file reference: relative to the bundle folder or ``package:<pkg>/<path>``. After
    resolving links the file must lie inside the bundle folder (or the package): no absolute paths, no
    ``..`` or symlink leading outside."""
    if not isinstance(ref, str) or not ref or "\0" in ref:
        raise ConfigError(src, field, f"is {ref!r}; expected a file name")
    if ref.startswith("package:"):  # an installed package, or the per-user policy cache (fetched on first use)
        root, rel, where = package_root(ref, src, field)
    else:
        if Path(ref).is_absolute():
            raise ConfigError(src, field, f"is the absolute path {ref!r}; expected a path relative to the bundle "
                                          "folder")
        root, rel = base, ref
        where = f"the bundle folder {str(base)!r}"
    try:
        path = (root / rel).resolve(strict=False)
        inside = path.is_relative_to(root.resolve())
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise ConfigError(src, field, f"{ref!r} cannot be resolved ({exc}); expected a regular file") from None
    if not inside:
        raise ConfigError(src, field, f"{ref!r} resolves to {str(path)!r}, outside {where}; expected a file inside it")
    if not path.is_file():
        raise ConfigError(src, field, f"file {str(path)!r} does not exist; expected the file named here")
    return path


def checked_file(ref: Any, base: Path, src: Path, where: str) -> Path:
    """Resolve a ``{path, sha256}`` reference and verify its hash (``where`` names the mapping)."""
    if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
        raise ConfigError(src, where, f"is {ref!r}; expected {{path: <file>, sha256: <hex>}}")
    path = resolve_file(ref["path"], base, src, f"{where}.path")
    digest = ref.get("sha256")
    if digest is None and (not ref["path"].startswith("package:") or path.suffix == ".onnx"):
        raise ConfigError(src, f"{where}.sha256", "is missing; expected the file's SHA-256 (every ONNX file and "
                                                  "every file inside a bundle folder carries one)")
    if digest is not None:
        actual = sha256_of(path)
        if str(digest).lower() != actual:
            raise ConfigError(src, f"{where}.sha256", f"is {digest}; the file {path.name} hashes to {actual} "
                                                      "(file changed or wrong file)")
    return path


def read_manifest(path: str | Path | None) -> tuple[Path, Any]:
    """(manifest path, parsed YAML) of a bundle folder, a manifest file, or None for the default."""
    if path is None:
        manifest_path = DEFAULT_MANIFEST
    else:
        p = Path(path)
        manifest_path = p / MANIFEST_NAME if p.is_dir() else p
        if not manifest_path.is_file():
            raise ConfigError(manifest_path, "", f"no bundle manifest here; expected a folder with {MANIFEST_NAME} "
                                                 "or a manifest file")
    return manifest_path, load_yaml(manifest_path)


def file_refs(node: Any, where: str = "") -> list[tuple[str, dict]]:
    """Every ``{path, ...}`` mapping in the manifest with its dotted location."""
    found = []
    if isinstance(node, dict):
        if isinstance(node.get("path"), str) and ("sha256" in node or where.endswith(".onnx")):
            found.append((where, node))
        for k, v in node.items():
            if k != "origin":
                found += file_refs(v, f"{where}.{k}".lstrip("."))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            found += file_refs(v, f"{where}[{i}]")
    return found


__all__ = ["DEFAULT_MANIFEST", "MANIFEST_NAME", "checked_file", "file_refs", "read_manifest", "resolve_file",
           "sha256_of"]
