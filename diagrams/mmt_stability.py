"""Stability of model-mediated teleoperation at a contact (``continuum_drake.analysis.model_mediated``):
the largest drift-correction gain for which the loop is stable, against the model-update
(link) rate, at 0.1, 0.5 and 2 s one-way delay, with the slave blocked (kappa = 1, the worst case;
a slave that gives way by a fraction raises the bound by 1 / kappa).

    python diagrams/mmt_stability.py [--out out/mmt_stability] [--quick] [--config FILE.yaml]

Writes critical_drift_gain.png and summary.json (the gains, the closed form they approach at
long delays, the spectral radius at the default gain) and the nonlinear check
(``experiments.mmt_stability``, nonlinear_check.png): a press of experiment 3 settled at each
delay, the slave's kappa and tau measured there, and a small perturbation at half and twice the
critical gain, its growth rate against the linear model's. ``--quick``: the map at 26 Hz only,
and the check at 0.5 s only, 8 s long.
"""  # noqa: E501 (its first line is the --help description)

import argparse
import json
import os
from dataclasses import replace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.analysis.model_mediated import critical_drift_gain, linearize_model_mediated  # noqa: E402
from continuum_drake.experiments.mmt_stability import (  # noqa: E402
    MmtStabilityStudy,
    check_around_critical,
    press_config,
)
from continuum_drake.experiments.scripting import (  # noqa: E402
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)
from continuum_drake.kinematics import tendon_jacobian  # noqa: E402
from continuum_drake.network.model_mediated import ModelRenderer  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.params import HAPTIC_RATE, HAPTOCT  # noqa: E402


def config(delay, rate):
    """Experiment 3's model-mediated loop with the renderer as shipped (the linear model's
    point)."""
    return press_config(delay, rate=rate, lifted=False)


def plot_nonlinear_check(traces, path):
    """The master's deviation after the perturbation, nonlinear loop and linear model, per delay
    (columns) and drift-gain factor (rows)."""
    factors = [r["factor"] for r in next(iter(traces.values()))]
    fig, axes = plt.subplots(
        len(factors), len(traces), figsize=(4.2 * len(traces), 3.0 * len(factors)), squeeze=False
    )
    for j, (delay, rows) in enumerate(traces.items()):
        for i, r in enumerate(rows):
            ax = axes[i][j]
            ax.semilogy(
                r["times"], np.maximum(r["deviation_nonlinear"], 1e-9), label="nonlinear loop"
            )
            ax.semilogy(
                r["times"], np.maximum(r["deviation_linear"], 1e-9), "--", label="linear model"
            )
            ax.axvspan(0.0, r["fit_stop_s"], color="0.92", label="fit window")
            ax.set_title(
                f"{delay:g} s, {r['factor']:g} x critical (g_d {r['drift_gain']:.2f}):\n"
                f"sigma {r['sigma_linear']:+.2f}, measured {r['envelope_rate_nonlinear']:+.2f} 1/s",
                fontsize=9,
            )
            ax.set_xlabel("time after the perturbation [s]")
            ax.set_ylim(1e-6, 1.0)
            ax.grid(True, alpha=0.3)
    for i in range(len(factors)):
        axes[i][0].set_ylabel("largest master deviation [rad or m]")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "mmt_stability"))
    args = parser.parse_args(argv)
    study = settings_from(args, MmtStabilityStudy, MmtStabilityStudy.quick_study)
    os.makedirs(args.out, exist_ok=True)
    gains = {}
    rates = study.rates
    reference_rate = min(rates, key=lambda r: abs(r - HAPTIC_RATE / 96))  # nearest 26 Hz
    for delay in study.delays:
        gains[delay] = [critical_drift_gain(config(delay, rate), high=50.0) for rate in rates]
        print(
            f"delay {delay:g} s: critical drift gain "
            + ", ".join(f"{g:.3f} at {r:.1f} Hz" for g, r in zip(gains[delay], rates)),
            flush=True,
        )
    c = config(0.5, reference_rate)
    renderer = ModelRenderer(c.channel.model_renderer, rate=c.haptic_rate, dynamics=c.device)
    J = tendon_jacobian(HAPTOCT.cable_offset)
    k_wall = renderer.gain * np.sum(np.maximum(J[:, 1], 0.0) ** 2) / HAPTOCT.cable_offset
    closed_form = (k_wall + c.operator.bend_stiffness) / k_wall
    default = {
        f"{d:g}": linearize_model_mediated(config(d, reference_rate)).spectral_radius()
        for d in study.delays
    }
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for delay in study.delays:
        ax.plot(rates, gains[delay], "o-", label=f"{delay:g} s one-way delay")
    ax.axhline(
        closed_form,
        color="k",
        ls=":",
        label=f"long-delay limit (k_wall + K_hand) / k_wall = {closed_form:.3f}",
    )
    ax.axhline(
        c.channel.model_renderer.drift_gain, color="tab:red", ls="--", label="default drift_gain"
    )
    ax.set_xscale("log")
    ax.set_xlabel("model-update (link) rate [Hz]")
    ax.set_ylabel("largest stable drift gain [-]")
    ax.set_title("Model-mediated loop at a contact (slave blocked, kappa = 1)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    save_figure_atomic(fig, os.path.join(args.out, "critical_drift_gain.png"))
    summary = {
        "rates_hz": list(rates),
        "critical_drift_gain": {f"{d:g}": g for d, g in gains.items()},
        "long_delay_limit": closed_form,
        "k_wall_N_m_per_rad": k_wall,
        "hand_bend_stiffness_N_m_per_rad": c.operator.bend_stiffness,
        "default_drift_gain": c.channel.model_renderer.drift_gain,
        "spectral_radius_at_default_26Hz": default,
    }
    checks, traces = {}, {}
    for delay in study.check_delays:
        press, rows = check_around_critical(delay, duration=study.check_duration)
        traces[delay] = rows
        checks[f"{delay:g}"] = {
            "kappa": press.point.kappa,
            "slave_time_constant_s": press.point.slave_time_constant,
            "critical_drift_gain": press.critical,
            "settled_shortfall_rad": press.lag,
            "critical_drift_gain_without_lag": critical_drift_gain(
                press.config, replace(press.point, slave_time_constant=0.0), high=1000.0
            ),
            "runs": [
                {
                    k: v
                    for k, v in r.items()
                    if k not in ("times", "deviation_nonlinear", "deviation_linear")
                }
                for r in rows
            ],
        }
        print(
            f"nonlinear check at {delay:g} s: kappa {press.point.kappa:.3f}, tau "
            f"{press.point.slave_time_constant:.3f} s, critical {press.critical:.2f}; "
            + "; ".join(
                f"{r['factor']:g} x: sigma {r['sigma_linear']:+.3f}, measured "
                f"{r['envelope_rate_nonlinear']:+.3f} 1/s"
                for r in rows
            ),
            flush=True,
        )
    plot_nonlinear_check(traces, os.path.join(args.out, "nonlinear_check.png"))
    agree = all(
        r["stable_linear"] == r["stable_nonlinear"] for c in checks.values() for r in c["runs"]
    )
    summary["nonlinear_check"] = {"quick": study.quick, "verdicts_agree": agree, "delays": checks}
    write_text_atomic(os.path.join(args.out, "summary.json"), json.dumps(summary, indent=2) + "\n")
    finish_run(args.out, study.quick, argv, study)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
