"""The benchmark command's file format (no timing assertions: benchmarks are not tests)."""

import json
import math

import pytest

from continuum_drake.tools import bench


def test_result_rejects_non_finite_values():
    with pytest.raises(ValueError, match="x_us"):
        bench.result("x_us", float("nan"), "us")
    with pytest.raises(ValueError, match="ratio"):
        bench.result("x_us", 1.0, "us", "ref", float("inf"))


def test_bench_writes_the_documented_json(tmp_path):
    out = tmp_path / "bench.json"
    bench.main(["--out", str(out), "--only", "bench_kinematics"])
    report = json.loads(out.read_text())
    assert "cores" in report["machine"]
    names = [r["name"] for r in report["results"]]
    assert names == ["allen_transform_us", "allen_transform_autodiff_us"]
    for r in report["results"]:
        assert set(r) == {"name", "value", "unit", "reference", "ratio"}
        assert r["value"] > 0 and math.isfinite(r["ratio"])
