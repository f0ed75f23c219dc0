"""A bundle is checked completely at load: bad command ranges and an unrecorded ONNX file are one BundleError line."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import pytest

from impaired_loco import policy_bundle
from impaired_loco.policy_bundle import BundleError, PolicyBundle
from impaired_loco.train.export import export_random_bundle


@pytest.fixture(scope="module")
def bundles(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("bundles")
    return export_random_bundle(root / "good"), export_random_bundle(root / "other", seed=1)


def edited(source: Path, target: Path, edit) -> Path:
    bundle = shutil.copytree(source, target)
    meta_path = bundle / policy_bundle.METADATA_FILE
    meta = json.loads(meta_path.read_text())
    edit(meta)
    # allow_nan: json writes NaN as the token NaN, which json (and so the loader) reads back.
    meta_path.write_text(json.dumps(meta, indent=2, allow_nan=True) + "\n")
    return bundle


def refusal(bundle: Path, backend: str) -> str:
    with pytest.raises(BundleError) as info:
        PolicyBundle.load(bundle, backend=backend)
    message = str(info.value)
    assert "\n" not in message
    return message


BAD_RANGES = {
    "inverted": ([[1.5, -1.0], [-0.3, 0.3], [-0.5, 0.5]], "vx .* not an ordered"),
    "nan": ([[math.nan, 1.5], [-0.3, 0.3], [-0.5, 0.5]], "vx .* not finite"),
    "inf": ([[-1.0, 1.5], [-0.3, math.inf], [-0.5, 0.5]], "vy .* not finite"),
    "without_zero": ([[-1.0, 1.5], [-0.3, 0.3], [0.1, 0.5]], "yaw rate .* containing zero"),
    "wrong_shape": ([[-1.0, 1.5], [-0.3, 0.3]], r"shape \(2, 2\)"),
    "not_numbers": ([["slow", "fast"], [-0.3, 0.3], [-0.5, 0.5]], "not a table of numbers"),
    "missing": (None, "not a table of numbers|shape"),
}


@pytest.mark.parametrize("case", sorted(BAD_RANGES))
@pytest.mark.parametrize("backend", policy_bundle.BACKENDS)
def test_bad_command_ranges_are_refused(bundles, tmp_path, case, backend):
    ranges, expected = BAD_RANGES[case]

    def edit(meta: dict) -> None:
        if ranges is None:
            del meta["command_ranges"]
        else:
            meta["command_ranges"] = ranges

    message = refusal(edited(bundles[0], tmp_path / case, edit), backend)
    assert "command_ranges" in message
    assert re.search(expected, message), message


@pytest.mark.parametrize("backend", policy_bundle.BACKENDS)
def test_another_bundles_onnx_without_its_recorded_hash_is_refused(bundles, tmp_path, backend):
    good, other = bundles
    swapped = edited(good, tmp_path / "swapped", lambda meta: meta.pop("onnx"))
    shutil.copy(other / policy_bundle.ONNX_FILE, swapped / policy_bundle.ONNX_FILE)
    message = refusal(swapped, backend)
    assert "actor.onnx has no recorded SHA-256" in message and "--add-onnx" in message


@pytest.mark.parametrize("key", ["sha256", "actor_pt_sha256"])
def test_an_onnx_record_without_a_hash_is_refused(bundles, tmp_path, key):
    bundle = edited(bundles[0], tmp_path / key, lambda meta: meta["onnx"].pop(key))
    for backend in policy_bundle.BACKENDS:
        assert f"has no '{key}'" in refusal(bundle, backend)


def test_metadata_that_is_not_an_object_is_refused(bundles, tmp_path):
    bundle = shutil.copytree(bundles[0], tmp_path / "list")
    (bundle / policy_bundle.METADATA_FILE).write_text("[1, 2]\n")
    assert "not a JSON object" in refusal(bundle, "onnxruntime")


def test_the_unedited_bundle_still_loads(bundles):
    for backend in policy_bundle.BACKENDS:
        assert PolicyBundle.load(bundles[0], backend=backend).command_ranges.shape == (3, 2)
