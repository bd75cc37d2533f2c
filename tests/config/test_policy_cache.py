"""The default policy pair without holosoma-inference installed: the pinned wheel is downloaded without its
dependencies, its two ONNX files land verified in the per-user cache (first use announces itself on one
line), the default bundle runs from there, a corrupted cache file is replaced, an unreachable index names
the command to run, and a ``package:`` reference never leaves its package or the cache."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from bat_deploy.apps.cli import main as bat_deploy
from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.bundle_files import DEFAULT_MANIFEST, resolve_file
from bat_deploy.config.policy_cache import HOLOSOMA, package_cache, sha256_file
from bat_deploy.core.errors import ConfigError

PAIR = [f"package:{HOLOSOMA.package}/{rel}" for rel in HOLOSOMA.files]
UNREACHABLE = {"PIP_CONFIG_FILE": os.devnull, "PIP_FIND_LINKS": "", "PIP_INDEX_URL": "http://127.0.0.1:9/simple",
               "PIP_EXTRA_INDEX_URL": "", "PIP_RETRIES": "0", "PIP_TIMEOUT": "2"}


@pytest.fixture
def no_package(monkeypatch, tmp_path):
    """holosoma-inference not importable, and an empty per-user cache under tmp_path."""
    monkeypatch.setitem(sys.modules, HOLOSOMA.package, None)  # find_spec() then reports it missing
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture(scope="module")
def filled_cache(tmp_path_factory) -> Path:
    """A cache filled once by `bat-deploy policies fetch` (the real download of the pinned wheel)."""
    cache = tmp_path_factory.mktemp("filled")
    mp = pytest.MonkeyPatch()
    mp.setenv("XDG_CACHE_HOME", str(cache))
    mp.setitem(sys.modules, HOLOSOMA.package, None)
    try:
        assert bat_deploy(["policies", "fetch"]) == 0
    finally:
        mp.undo()
    return cache


def test_fetch_caches_the_pinned_pair_and_the_default_bundle_runs_from_it(filled_cache, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, HOLOSOMA.package, None)
    monkeypatch.setenv("XDG_CACHE_HOME", str(filled_cache))
    root = package_cache(HOLOSOMA)
    assert root.is_relative_to(filled_cache / "bat-deploy" / "policies")
    for rel, pin in HOLOSOMA.files.items():
        assert sha256_file(root / rel) == pin
    assert sorted(p.name for p in root.rglob("*") if p.is_file()) == sorted(Path(r).name for r in HOLOSOMA.files)
    b = load_bundle(None)
    assert b.controllers["pi_d"].onnx_path == root / "models/loco/g1_29dof/fastsac_g1_29dof.onnx"
    assert b.controllers["pi_c"].clip_frames == 6574
    assert "fetching" not in capsys.readouterr().err  # already cached: nothing is downloaded again
    assert bat_deploy(["policies", "status"]) == 0
    out = capsys.readouterr().out
    assert out.count("cache (") == 2 and "missing" not in out


def test_first_use_fetches_with_one_progress_line(no_package, capsys):
    path = resolve_file(PAIR[1], DEFAULT_MANIFEST.parent, DEFAULT_MANIFEST, "controllers.pi_c.onnx.path")
    err = capsys.readouterr().err
    assert err.count("fetching the default policy pair: holosoma-inference==0.1.3") == 1
    assert "each matching its pinned SHA-256" in err
    assert path.is_relative_to(no_package)
    assert sha256_file(path) == HOLOSOMA.files["models/wbt/ppo_g1_29dof_dancing.onnx"]


def test_a_corrupted_cache_file_is_fetched_again(no_package, filled_cache, capsys):
    import shutil

    shutil.copytree(filled_cache / "bat-deploy", no_package / "bat-deploy")
    victim = package_cache(HOLOSOMA) / "models/loco/g1_29dof/fastsac_g1_29dof.onnx"
    victim.write_bytes(victim.read_bytes()[:-1] + b"\0")
    assert bat_deploy(["policies", "status"]) == 0
    assert "CORRUPT" in capsys.readouterr().out
    path = resolve_file(PAIR[0], DEFAULT_MANIFEST.parent, DEFAULT_MANIFEST, "controllers.pi_d.onnx.path")
    assert "fetching" in capsys.readouterr().err
    assert path == victim and sha256_file(victim) == HOLOSOMA.files["models/loco/g1_29dof/fastsac_g1_29dof.onnx"]


def test_unreachable_index_names_what_to_run_and_nothing_runs(no_package, monkeypatch, capsys, tmp_path):
    for k, v in UNREACHABLE.items():
        monkeypatch.setenv(k, v)
    code = bat_deploy(["--sim", "mujoco", "--max-s", "1", "--quiet", "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2
    assert "could not download holosoma-inference==0.1.3 from the package index" in err
    assert "`bat-deploy policies fetch`" in err and "default_bundle.yaml" in err
    assert not (tmp_path / "runs").exists()
    assert not package_cache(HOLOSOMA).exists()


def test_references_stay_inside_the_package_or_the_cache(no_package, filled_cache, tmp_path):
    src = tmp_path / "bundle.yaml"
    with pytest.raises(ConfigError, match="outside package 'json'"):
        resolve_file("package:json/../os.py", tmp_path, src, "controllers.pi_d.onnx.path")
    with pytest.raises(ConfigError, match=r"outside package 'holosoma_inference' \(the policy cache"):
        resolve_file("package:holosoma_inference/../../x.onnx", tmp_path, src, "controllers.pi_d.onnx.path")
    with pytest.raises(ConfigError, match="expected package:<package>/<path"):
        resolve_file("package:json//etc/passwd", tmp_path, src, "controllers.pi_d.onnx.path")
    # a cached file that is a link to somewhere else is refused, even when that file has the right bytes
    rel = "models/loco/g1_29dof/fastsac_g1_29dof.onnx"
    outside = tmp_path / "elsewhere.onnx"
    outside.write_bytes((filled_cache / "bat-deploy" / "policies" / HOLOSOMA.folder_name / HOLOSOMA.package
                         / rel).read_bytes())
    link = package_cache(HOLOSOMA) / rel
    link.parent.mkdir(parents=True)
    link.symlink_to(outside)
    with pytest.raises(ConfigError, match=r"outside package 'holosoma_inference' \(the policy cache"):
        resolve_file(PAIR[0], tmp_path, src, "controllers.pi_d.onnx.path")
