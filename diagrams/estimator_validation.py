"""Validation of the minimum-energy curvature estimator (Ch. 3.3, after Figs. 3.6-3.7).

The simulated hanging OctArm of Table 3.1 is the ground truth (the dissertation used three IMUs
per section). Each case drives PccPlant with constant joint torques to static equilibrium,
feeds its section_bends to both estimators and compares the mid-point and tip orientation of
every section (relative to the section's base). A dynamic case runs experiment 7 of Table 3.2
and estimates along the motion. Writes under out/estimator/: errors.csv, errors.png,
dynamic.png, and prints a summary.

    python diagrams/estimator_validation.py [--out out/estimator] [--quick]
"""

import argparse
import csv
import io
import os
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.estimator import METHODS, CurvatureEstimator, orientation_errors  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.pcc_experiments import (  # noqa: E402
    STEP_TIME,
    TABLE_3_2,
    StepTorques,
    build_experiment_diagram,
    experiment_model,
    run_experiment,
    simulate,
)

# (category, name, torques on [u1, v1, u2, v2, u3, v3, u4, v4]) [N m]
CASES = [
    ("equal torque (planar)", "proximal v 1", [0, 1, 0, 1, 0, 0, 0, 0]),
    ("equal torque (planar)", "distal u 1", [0, 0, 0, 0, 1, 0, 1, 0]),
    ("equal torque (planar)", "both v 1", [0, 1, 0, 1, 0, 1, 0, 1]),
    ("equal torque (planar)", "S: proximal -2, distal +1 (u)", [-2, 0, -2, 0, 1, 0, 1, 0]),
    ("equal torque (planar)", "both v 1.5", [0, 1.5, 0, 1.5, 0, 1.5, 0, 1.5]),
    ("under-actuated S", "proximal v +1.5 / -1.0", [0, 1.5, 0, -1.0, 0, 0, 0, 0]),
    ("under-actuated S", "distal u +1.0 / -1.5", [0, 0, 0, 0, 1.0, 0, -1.5, 0]),
    ("under-actuated S", "both sections S", [0, 1.2, 0, -0.8, 0, -0.6, 0, 0.9]),
    ("spatial", "orthogonal planes (exp 6)", [0, 1, 0, 1, 1, 0, 1, 0]),
    ("spatial", "oblique proximal", [0.7, 0.7, 0.7, 0.7, 0, 0, 0, 0]),
    ("spatial", "oblique both", [0.7, 0.7, 0.7, 0.7, -0.5, 0.9, -0.5, 0.9]),
    ("spatial", "twisted S", [0, 1.2, 0.6, -0.8, 0.8, 0, -0.4, 0.9]),
]
QUICK_CASES = [CASES[2], CASES[5], CASES[9]]


def equilibrium(model, tau, settle=15.0):
    """Static equilibrium of the plant under tau, stepped on at STEP_TIME and held for settle [s]."""
    diagram, logger = build_experiment_diagram(model, StepTorques(np.asarray(tau, dtype=float)))
    _, x, _ = simulate(diagram, logger, STEP_TIME + settle)
    q = x[-1, : model.nq]
    residual = np.abs(model.static_residual(q, tau)).max()
    if residual > 1e-6:
        raise RuntimeError(f"not at equilibrium {settle} s after the step (residual {residual:.2e} N m)")
    return q


def time_estimate(estimator, bends, repeats=20):
    estimator.estimate(bends)
    start = time.perf_counter()
    for _ in range(repeats):
        q, info = estimator.estimate(bends)
    return q, info, (time.perf_counter() - start) / repeats


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("out", "estimator"))
    parser.add_argument("--quick", action="store_true", help="three static cases and a 9 s dynamic run")
    args = parser.parse_args(argv)

    model = experiment_model()
    estimators = {m: CurvatureEstimator(model, m) for m in METHODS}
    cases = QUICK_CASES if args.quick else CASES
    rows = []
    for k, (category, name, tau) in enumerate(cases):
        print(f"[{k + 1}/{len(cases) + 1}] {category}: {name} ...", file=sys.stderr, flush=True)
        q_true = equilibrium(model, tau)
        bends = model.section_bends(q_true)
        for method, estimator in estimators.items():
            q, info, seconds = time_estimate(estimator, bends)
            errors = orientation_errors(model, q, q_true)
            for i in range(model.num_sections):
                rows.append({"case": name, "category": category, "method": method, "section": i,
                             "mid_error_rad": errors[i, 0], "tip_error_rad": errors[i, 1],
                             "joint_error_rad": np.abs(q - q_true).max(), "estimate_us": 1e6 * seconds,
                             "converged": info["converged"]})

    print(f"[{len(cases) + 1}/{len(cases) + 1}] dynamic: experiment 7 ...", file=sys.stderr, flush=True)
    duration = 9.0 if args.quick else 20.0
    model7, t, x, _ = run_experiment(TABLE_3_2[6], duration=duration)
    every = max(1, int(round(0.05 / (t[1] - t[0]))))
    t, x = t[::every], x[::every]
    dynamic = {m: [] for m in METHODS}
    for method, estimator in estimators.items():
        warm = None
        for xi in x:
            q_true = xi[: model7.nq]
            q, _ = estimator.estimate(model7.section_bends(q_true), warm_start=warm)
            warm = q
            dynamic[method].append(orientation_errors(model7, q, q_true).max())
    for method in METHODS:
        errors = np.array(dynamic[method])
        rows.append({"case": "experiment 7 (during motion)", "category": "dynamic", "method": method,
                     "section": "all", "mid_error_rad": errors.max(), "tip_error_rad": errors.max(),
                     "joint_error_rad": float("nan"), "estimate_us": float("nan"), "converged": True})

    os.makedirs(args.out, exist_ok=True)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.3e}" if isinstance(v, float) else v) for k, v in row.items()})
    write_text_atomic(os.path.join(args.out, "errors.csv"), buffer.getvalue())

    static = [r for r in rows if r["category"] != "dynamic"]
    names = list(dict.fromkeys(r["case"] for r in static))
    fig, ax = plt.subplots(figsize=(10, 4.2))
    width = 0.38
    for m_index, method in enumerate(METHODS):
        worst = [max(max(r["mid_error_rad"], r["tip_error_rad"]) for r in static
                     if r["case"] == name and r["method"] == method) for name in names]
        ax.bar(np.arange(len(names)) + (m_index - 0.5) * width, np.maximum(worst, 1e-16), width, label=method)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(names)))
    ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("worst mid/tip orientation error [rad]")
    ax.set_title("Minimum-energy estimate vs. simulated equilibrium (hanging OctArm, Table 3.1)")
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(args.out, "errors.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.4))
    for method in METHODS:
        ax.semilogy(t, np.maximum(dynamic[method], 1e-16), label=method)
    ax.axvline(5.0, color="0.7", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("worst orientation error [rad]")
    ax.set_title("Experiment 7: the static estimator during motion")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(args.out, "dynamic.png"), dpi=110)
    plt.close(fig)

    print(f"{'category':<24} {'case':<32} {'method':<11} {'worst error [rad]':>17} {'us':>8}")
    for name in names + ["experiment 7 (during motion)"]:
        for method in METHODS:
            sel = [r for r in rows if r["case"] == name and r["method"] == method]
            worst = max(max(r["mid_error_rad"], r["tip_error_rad"]) for r in sel)
            print(f"{sel[0]['category']:<24} {name:<32} {method:<11} {worst:17.2e} {sel[0]['estimate_us']:8.0f}")
    print(f"wrote {args.out}/errors.csv, errors.png, dynamic.png")


if __name__ == "__main__":
    main()
