"""Bundles (impaired_loco/train/export.py, policy_bundle): the exported contract and the two runtime backends."""

import json

import numpy as np
import pytest

from impaired_loco import policy_bundle


def test_bundle_roundtrip_and_contract_check(random_bundle, tmp_path):
    path = random_bundle
    bundle = policy_bundle.PolicyBundle.load(path)
    out = bundle.act(np.zeros(65), np.zeros((30, 65)))
    assert out.action.shape == (12,) and np.all(np.isfinite(out.action))
    assert out.status_prob.shape == (13,) and out.status_prob.sum() == pytest.approx(1.0, abs=1e-5)
    meta = json.loads((path / "metadata.json").read_text())
    meta["joint_names"] = list(reversed(meta["joint_names"]))
    (path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(policy_bundle.BundleError, match="joint_names"):
        policy_bundle.PolicyBundle.load(path)
    with pytest.raises(policy_bundle.BundleError, match="no policy bundle"):
        policy_bundle.PolicyBundle.load(tmp_path / "missing")


@pytest.mark.parametrize("name", ["go1_fault_aware", "go1_baseline"])
def test_onnxruntime_backend_acts_like_torchscript(name):
    torchscript = policy_bundle.PolicyBundle.load(name)
    onnx = policy_bundle.PolicyBundle.load(name, backend="onnxruntime")
    rng = np.random.default_rng(0)
    for batch in ((), (5,)):
        obs, history = rng.normal(size=batch + (65,)), rng.normal(size=batch + (30, 65))
        a, b = torchscript.act(obs, history), onnx.act(obs, history)
        for field in ("action", "latent", "status_prob"):
            assert getattr(a, field).shape == getattr(b, field).shape
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-4)
    with pytest.raises(policy_bundle.BundleError, match="valid: torchscript, onnxruntime"):
        policy_bundle.PolicyBundle.load(name, backend="tensorrt")
