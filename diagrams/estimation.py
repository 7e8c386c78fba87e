"""The dynamic state estimator on a moving OctArm (docs/estimation.md).

The settings are ``continuum_drake.experiments.estimation_tracking.EstimationStudy``: the
OctArm swinging under sinusoidal torques, its encoders, gyroscopes and accelerometers, and the
extended Kalman filter once with the plant's model and once with stiffness +20 % and mass
-20 %. Writes <out>/summary.json (RMS errors, NEES, normalised errors), <out>/tracking.png (a
distal joint, true and estimated, and the errors of q) and <out>/run.json.

    python diagrams/estimation.py [--out out/estimation] [--config FILE.yaml] [--print-config]
                                  [--quick]
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.estimation_tracking import EstimationStudy, run_study  # noqa: E402
from continuum_drake.experiments.scripting import add_run_arguments, finish_run, settings_from  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402

LABELS = {"plant_model": "the plant's model", "perturbed_model": "stiffness +20 %, mass -20 %"}


def plot_tracking(runs, path, joint=8):
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    first = next(iter(runs.values()))
    top.plot(first["times"], first["truth"][:, joint], "k", lw=2, label="true (simulated plant)")
    for name, run in runs.items():
        top.plot(run["times"], run["estimate"][:, joint], "--", label=f"estimated, {LABELS[name]}")
        nq = run["truth"].shape[1] // 2
        error = np.sqrt(((run["estimate"][:, :nq] - run["truth"][:, :nq]) ** 2).mean(axis=1))
        bottom.semilogy(run["times"], np.maximum(error, 1e-6), label=LABELS[name])
    top.set_ylabel(f"q[{joint}] (distal section, u) [rad]")
    top.legend(fontsize=8)
    bottom.set_ylabel("RMS error of q over the joints [rad]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=8)
    fig.suptitle("Extended Kalman filter of the OctArm's state (encoders, gyros, accelerometers)")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "estimation"))
    args = parser.parse_args(argv)
    try:
        settings = settings_from(args, EstimationStudy, EstimationStudy.quick_study)
    except ValueError as error:
        parser.error(str(error))
    out = args.out
    os.makedirs(out, exist_ok=True)
    print(f"estimation: two {settings.duration:g} s runs ...", flush=True)
    summary, runs = run_study(settings)
    write_text_atomic(os.path.join(out, "summary.json"), json.dumps(summary, indent=2) + "\n")
    png = os.path.join(out, "tracking.png")
    plot_tracking(runs, png)
    finish_run(out, settings.quick, argv if argv is not None else sys.argv[1:], settings)
    for name, s in summary.items():
        print(
            f"{LABELS[name]:<28} RMS q error {1e3 * s['rms_q_error_rad']:7.2f} mrad "
            f"(motion {s['rms_q_rad']:.2f} rad RMS), mean NEES {s['mean_nees']:.3g} "
            f"({s['nees_dof']} dof, {100 * s['nees_within_95']:.0f} % within the 95 % bounds); "
            f"static estimator {1e3 * s['static_rms_q_error_rad']:.2f} mrad "
            f"({s['static_over_dynamic']:.2f} x)"
        )
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
