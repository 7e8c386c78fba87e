"""The project's benchmarks: ``make bench`` (``python -m continuum_drake.bench``).

Writes ``out/bench.json``::

    {"machine": "<cpu model, cores>",
     "results": [{"name": str, "value": float, "unit": str,
                  "reference": str or null, "ratio": float or null}]}

and prints it as a table. Speed is reported as an absolute figure on the machine named in
the file and, where a reference exists, as a ratio against it measured in the same process.
Each benchmark is a function returning a list of result dicts; add new ones to BENCHMARKS.
"""

import argparse
import json
import os
import platform
import sys
import time

import numpy as np


def machine_description():
    """CPU model and core count, e.g. "AMD EPYC, 2 cores"."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def result(name, value, unit, reference=None, ratio=None):
    """One benchmark entry; value and ratio must be finite numbers."""
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"benchmark {name}: value is not finite ({value})")
    if ratio is not None:
        ratio = float(ratio)
        if not np.isfinite(ratio):
            raise ValueError(f"benchmark {name}: ratio is not finite ({ratio})")
    return {"name": name, "value": value, "unit": unit, "reference": reference, "ratio": ratio}


def time_per_call(function, min_time=0.2, repeats=5):
    """Best-of-``repeats`` seconds per call of ``function()``, each repeat >= min_time [s]."""
    function()
    calls = 1
    while True:
        start = time.perf_counter()
        for _ in range(calls):
            function()
        elapsed = time.perf_counter() - start
        if elapsed >= min_time / repeats:
            break
        calls *= 2
    best = elapsed / calls
    for _ in range(repeats - 1):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def bench_kinematics():
    """allen_transform per call, float and AutoDiffXd, against Drake's own rotation algebra."""
    from pydrake.autodiffutils import InitializeAutoDiff
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform, RotationMatrix

    from continuum_drake.kinematics import allen_transform

    u, v, s = 0.3, -0.5, 0.19
    theta = np.hypot(u, v)
    axis = np.array([u, v, 0.0]) / theta
    position = np.array([-(np.cos(theta) - 1) / theta**2 * s * v, (np.cos(theta) - 1) / theta**2 * s * u,
                         np.sin(theta) / theta * s])

    def drake_reference():
        return RigidTransform(RotationMatrix(AngleAxis(theta, axis)), position).GetAsMatrix4()

    np.testing.assert_allclose(drake_reference(), allen_transform(u, v, s), atol=1e-12)
    t_float = time_per_call(lambda: allen_transform(u, v, s))
    t_drake = time_per_call(drake_reference)
    x = InitializeAutoDiff(np.array([u, v, s])).ravel()
    t_ad = time_per_call(lambda: allen_transform(*x))
    return [
        result("allen_transform_us", 1e6 * t_float, "us/call",
               "Drake RigidTransform(RotationMatrix(AngleAxis)) from Python", t_float / t_drake),
        result("allen_transform_autodiff_us", 1e6 * t_ad, "us/call", "allen_transform (float)", t_ad / t_float),
    ]


BENCHMARKS = [bench_kinematics]


def format_table(report):
    lines = [f"machine: {report['machine']}",
             f"{'name':<36} {'value':>12} {'unit':<12} {'ratio':>9}  reference"]
    for r in report["results"]:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:9.3g}"
        lines.append(f"{r['name']:<36} {r['value']:12.4g} {r['unit']:<12} {ratio:>9}  {r['reference'] or ''}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run the continuum_drake benchmarks.")
    parser.add_argument("--out", default=os.path.join("out", "bench.json"))
    parser.add_argument("--only", nargs="*", help="names of benchmark functions to run")
    args = parser.parse_args(argv)

    selected = [b for b in BENCHMARKS if not args.only or b.__name__ in args.only]
    results = []
    for k, bench in enumerate(selected):
        print(f"[{k + 1}/{len(selected)}] {bench.__name__} ...", file=sys.stderr, flush=True)
        results.extend(bench())
    report = {"machine": machine_description(), "results": results}

    from continuum_drake.outputs import write_text_atomic

    write_text_atomic(args.out, json.dumps(report, indent=2) + "\n")
    print(format_table(report))
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    main()
