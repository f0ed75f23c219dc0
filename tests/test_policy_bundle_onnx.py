"""The bundle's ONNX file: written and checked at export, refused when it no longer matches actor.pt."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from impaired_loco import policy_bundle
from impaired_loco.policy_bundle import BundleError, PolicyBundle
from impaired_loco.train.export import export_random_bundle, write_onnx


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory):
    return export_random_bundle(tmp_path_factory.mktemp("bundles") / "rand")


def test_export_writes_the_onnx_file_and_records_it(bundle_dir):
    meta = json.loads((bundle_dir / policy_bundle.METADATA_FILE).read_text())
    record = meta["onnx"]
    assert record["file"] == policy_bundle.ONNX_FILE
    assert record["sha256"] == policy_bundle.file_sha256(bundle_dir / policy_bundle.ONNX_FILE)
    assert record["actor_pt_sha256"] == policy_bundle.file_sha256(bundle_dir / policy_bundle.ACTOR_FILE)
    assert 0.0 <= record["parity_max_abs_error"] <= policy_bundle.BACKEND_PARITY_TOL == record["parity_tolerance"]
    rng = np.random.default_rng(0)
    obs, history = rng.normal(size=(3, 65)), rng.normal(size=(3, 30, 65))
    a = PolicyBundle.load(bundle_dir).act(obs, history)
    b = PolicyBundle.load(bundle_dir, backend="onnxruntime").act(obs, history)
    for field in ("action", "latent", "status_prob"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=policy_bundle.BACKEND_PARITY_TOL)


def test_a_replaced_actor_pt_is_refused_by_both_backends(bundle_dir, tmp_path):
    other = export_random_bundle(tmp_path / "other", seed=1)
    tampered = shutil.copytree(bundle_dir, tmp_path / "tampered")
    shutil.copy(other / policy_bundle.ACTOR_FILE, tampered / policy_bundle.ACTOR_FILE)
    for backend in policy_bundle.BACKENDS:
        with pytest.raises(BundleError, match="SHA-256 differs.*--add-onnx"):
            PolicyBundle.load(tampered, backend=backend)
    write_onnx(tampered)  # re-export: the pair matches again
    PolicyBundle.load(tampered, backend="onnxruntime")


def test_a_bundle_without_onnx_runs_torchscript_and_says_how_to_add_it(bundle_dir, tmp_path):
    old = shutil.copytree(bundle_dir, tmp_path / "old")
    (old / policy_bundle.ONNX_FILE).unlink()
    meta = json.loads((old / policy_bundle.METADATA_FILE).read_text())
    del meta["onnx"]
    (old / policy_bundle.METADATA_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    PolicyBundle.load(old, backend="torchscript")
    with pytest.raises(BundleError, match="has no actor.onnx.*--add-onnx"):
        PolicyBundle.load(old, backend="onnxruntime")
    write_onnx(old)  # what `python -m impaired_loco.train.export --add-onnx` does: only "onnx" is added
    new = json.loads((old / policy_bundle.METADATA_FILE).read_text())
    assert {k: v for k, v in new.items() if k != "onnx"} == meta
    PolicyBundle.load(old, backend="onnxruntime")


@pytest.mark.parametrize("name", ["go1_fault_aware", "go1_baseline", "go1_normal_only"])
def test_shipped_bundles_load_with_both_backends(name):
    for backend in policy_bundle.BACKENDS:
        assert PolicyBundle.load(name, backend=backend).backend == backend
