"""Delay and stability of the direct force-reflecting teleoperation loop (2.4, 5.1.1).

Linearises the multi-rate loop of Fig. 2.7 (2.5 kHz haptic, 26 Hz link, 2 ms slave, 4 ms
controller) about rest and maps its stability: spectral radius of the monodromy over
one-way delay x C_e and C_e x C_de, the critical delay of each C_e, the largest C_e stable at
0.1 s, the assembled linear model checked against the AutoDiffXd Jacobian of the whole
diagram, and three points checked against the nonlinear diagram. Also the largest passive wall
stiffness rendered locally (2.5 kHz) and over the link (26 Hz) by Colgate and Schenkel's
b > K T / 2 + B. Writes out/delay_stability/*.png and results.json.

    python diagrams/delay_stability.py [--quick] [--out out/delay_stability]
"""

import argparse
import json
import os
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.analysis import (  # noqa: E402
    SEEDED_BLOCKS,
    SHARED_BLOCKS,
    analysis_config,
    critical_value,
    delay_stability_map,
    diagram_jacobian,
    jacobian_mismatch,
    linear_jacobian,
    linearize_teleoperation,
    validate_point,
)
from continuum_drake.haptoct import HAPTIC_RATE, DeviceDynamics  # noqa: E402
from continuum_drake.network import DEFAULT_LINK_RATE, LinkParams, WaveParams  # noqa: E402
from continuum_drake.teleop import DISTAL, run_teleoperation  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402

WAVE_CASES = (  # (label, one-way delay [s], jitter [s])
    ("0.1 s", 0.1, 0.0),
    ("0.5 s", 0.5, 0.0),
    ("2 s", 2.0, 0.0),
    ("0.5 s + 50 ms jitter", 0.5, 0.05),
)

VALIDATION = (  # (label, delay [s], C_e [N/m], perturbation amplitude, window [s])
    ("clearly stable", 0.1, 300.0, 0.02, (1.0, 3.0)),
    ("near critical", 0.1, 470.0, 0.01, (1.0, 5.0)),
    ("clearly unstable", 0.1, 800.0, 0.0005, (0.5, 2.5)),
)


def progress(done, total, label):
    print(f"\r  {label}: {done}/{total}", end="" if done < total else "\n", file=sys.stderr, flush=True)


def run_map(delays, gains, config_for, label):
    rho = np.zeros((len(delays), len(gains)))
    for i, d in enumerate(delays):
        rho[i] = delay_stability_map(config_for, [d], gains)[0][0]
        progress(i + 1, len(delays), label)
    return rho


def plot_map(x, y, rho, xlabel, ylabel, title, path, xlog=True):
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    sigma = np.log(rho) / 0.192
    mesh = ax.pcolormesh(x, y, sigma, shading="auto", cmap="RdBu_r", vmin=-6, vmax=6)
    ax.contour(x, y, rho, levels=[1.0], colors="k", linewidths=1.5)
    fig.colorbar(mesh, ax=ax, label="growth rate sigma [1/s] (black: rho = 1)")
    if xlog:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def max_length_forces(C_e, delay=0.1):
    """Experiment 1 (2.2.9.1) with the slave in the loop at gain C_e and the given one-way delay:
    the distal cables' force at the end [N], with the 13 cm virtual limit (as run in 2.2.9.1)
    and without it (the slave-error force C_e e alone)."""
    from dataclasses import replace

    from continuum_drake.teleop import experiment_config, simulate_teleoperation

    out = {}
    base = experiment_config("max_length", delay, with_slave=True)
    for label, l_max in (("with_13cm_limit", base.impedance.l_max), ("slave_error_only", (0.2, 0.2, 0.2))):
        config = replace(base, impedance=replace(base.impedance, C_e=C_e, l_max=l_max))
        summary = simulate_teleoperation(config).summary
        out[label] = {"final_distal_forces_N": summary["final_distal_forces_N"],
                      "max_cable_force_N": summary["max_cable_force_N"]}
    return out


def autodiff_check(out, delay=0.1, C_e=467.0, ticks=960):
    """The assembled linear model against the AutoDiffXd Jacobian of the whole diagram over
    ``ticks`` haptic periods (960: two hyperperiods, the 0.2 s round trip included); writes
    autodiff_check.png (the mismatch of each block pair) and returns the numbers."""
    config = analysis_config(delay, C_e=C_e)
    started = time.perf_counter()
    J, rows, columns = diagram_jacobian(config, ticks)
    seconds = time.perf_counter() - started
    mismatch = jacobian_mismatch(J, linear_jacobian(linearize_teleoperation(config), ticks), rows, columns)
    worst = max(mismatch, key=mismatch.get)
    grid = np.array([[mismatch[(r, c)] for c in SEEDED_BLOCKS] for r in SHARED_BLOCKS])
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    image = ax.imshow(np.log10(np.maximum(grid, 1e-17)), cmap="viridis", vmin=-17, vmax=-8)
    ax.set_xticks(range(len(SEEDED_BLOCKS)), SEEDED_BLOCKS, rotation=30)
    ax.set_yticks(range(len(SHARED_BLOCKS)), SHARED_BLOCKS)
    ax.set_xlabel("initial state block")
    ax.set_ylabel("state block after the ticks")
    fig.colorbar(image, ax=ax, label="log10 relative mismatch")
    ax.set_title(f"Assembled model vs AutoDiffXd of the whole diagram\n{ticks} ticks at {delay:g} s, C_e {C_e:g} N/m",
                 fontsize=9)
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(out, "autodiff_check.png"), dpi=110)
    plt.close(fig)
    return {"one_way_delay_s": delay, "C_e": C_e, "ticks": ticks, "max_relative_mismatch": max(mismatch.values()),
            "worst_block_pair": list(worst), "jacobian_shape": list(J.shape), "autodiff_seconds": seconds}


def run_wave_cases(out):
    """Experiment 3 over the wave channel: stability, observed energy and the costs."""
    b = WaveParams().b
    cases = []
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for k, (label, delay, jitter) in enumerate(WAVE_CASES):
        result = run_teleoperation(
            "unknown_obstacle", one_way_delay=delay, channel="wave",
            master_to_slave=LinkParams(delay=delay, jitter=jitter, seed=0),
            slave_to_master=LinkParams(delay=delay, jitter=jitter, seed=1))
        s, t = result.signals, result.times
        lag = int(round(delay / (t[1] - t[0])))
        late = t > t[-1] - 8.0
        master_then = np.vstack([np.repeat(s["master"][:1], lag, axis=0), s["master"][: len(t) - lag]])
        drift = np.abs(s["command"][late, 3 * DISTAL: 3 * DISTAL + 2]
                       - master_then[late, 3 * DISTAL: 3 * DISTAL + 2]).mean()
        bend = np.abs(s["slave"][:, 3 * DISTAL: 3 * DISTAL + 2]).max()
        cases.append({"label": label, "delay_s": delay, "jitter_s": jitter,
                      "stable": bool(result.summary["finite"] and bend < 1.0),
                      "max_slave_bend_rad": float(bend),
                      "min_observed_energy_J": float(s["energy"].min()),
                      "felt_mass_kg": b * delay, "felt_stiffness_N_per_m": b / delay,
                      "position_drift_rad": float(drift),
                      "obstacle_direction_error_deg": result.summary.get("obstacle_direction_error_deg", float("nan")),
                      "contact_force_fraction": result.summary.get("contact_force_fraction", float("nan")),
                      "real_time_factor": result.real_time_factor})
        ax.plot(t, s["energy"][:, 0], label=label)
        progress(k + 1, len(WAVE_CASES), "wave cases")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("observed energy E [J]")
    ax.set_title(f"Wave channel (b = {b:g} N s/m per cable) with passivity control", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(out, "wave_energy.png"), dpi=110)
    plt.close(fig)
    return cases


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("out", "delay_stability"))
    parser.add_argument("--quick", action="store_true", help="coarse grids, no validation runs")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    n = 5 if args.quick else 13
    delays = np.linspace(0.0, 0.3, n)
    gains = np.geomspace(100.0, 3000.0, n)
    print("[1/6] delay x C_e map (C_de = 10 N s/m)", file=sys.stderr)
    rho_delay = run_map(delays, gains, lambda d, g: analysis_config(d, C_e=g), "delays")
    plot_map(gains, delays, rho_delay, "C_e [N/m]", "one-way delay [s]",
             "Direct force reflection, 2.5 kHz haptic / 26 Hz link", os.path.join(args.out, "map_delay_Ce.png"))
    print("[2/6] C_e x C_de map at 0.1 s", file=sys.stderr)
    rates = np.linspace(0.0, 40.0, n)
    rho_rate = run_map(rates, gains, lambda cde, g: analysis_config(0.1, C_e=g, C_de=cde), "C_de values")
    plot_map(gains, rates, rho_rate, "C_e [N/m]", "C_de [N s/m]", "At 0.1 s one-way delay",
             os.path.join(args.out, "map_Ce_Cde.png"))
    critical_delay = [critical_value(delays, rho_delay[:, j]) for j in range(len(gains))]
    fine = np.geomspace(100.0, 3000.0, 25 if args.quick else 60)
    rho_fine = delay_stability_map(lambda d, g: analysis_config(d, C_e=g), [0.1], fine)[0][0]
    largest = critical_value(fine, rho_fine)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(gains, [np.nan if c is None else c for c in critical_delay], "o-")
    ax.set_xscale("log")
    ax.set_xlabel("C_e [N/m]")
    ax.set_ylabel("critical one-way delay [s]")
    ax.set_title("Smallest unstable delay per gain (none plotted: stable over 0-0.3 s)", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(args.out, "critical_delay.png"), dpi=110)
    plt.close(fig)

    # Colgate-Schenkel: passive iff b > K T / 2 + B, i.e. K_max = 2 (b - B) / T (B = 0 here).
    b_axial = DeviceDynamics().axial_damping / 3  # the device's axial damping shared by its 3 cables
    walls = {"local_2500Hz_N_per_m": 2 * b_axial * HAPTIC_RATE,
             "over_link_26Hz_N_per_m": 2 * b_axial * DEFAULT_LINK_RATE}
    max_length = None if largest is None else max_length_forces(largest)
    results = {"delays_s": delays.tolist(), "C_e_N_per_m": gains.tolist(), "rho_delay_Ce": rho_delay.tolist(),
               "C_de_N_s_per_m": rates.tolist(), "rho_Ce_Cde": rho_rate.tolist(),
               "critical_delay_s": critical_delay, "largest_stable_C_e_at_0.1s": largest,
               "error_force_for_9mm_at_that_C_e_N": None if largest is None else largest * 0.009,
               "max_length_at_that_C_e": max_length,
               "passive_wall_stiffness": walls}
    print("[3/6] linear model vs the AutoDiffXd Jacobian of the whole diagram", file=sys.stderr)
    results["autodiff_check"] = autodiff_check(args.out)
    if not args.quick:
        print("[4/6] validation against the nonlinear diagram", file=sys.stderr)
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
        checks = []
        for k, (label, delay, ce, amp, (t0, t1)) in enumerate(VALIDATION):
            r = validate_point(analysis_config(delay, C_e=ce, duration=t1 + 0.5), np.tile([amp, amp, amp / 10], 3), t0, t1)
            checks.append({"label": label, "delay_s": delay, "C_e": ce, "window_s": [t0, t1],
                           **{key: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v)) for key, v in r.items()
                              if not isinstance(v, np.ndarray)}})
            axes[k].semilogy(r["times"], r["deviation_nonlinear"], label="nonlinear diagram")
            axes[k].semilogy(r["times"], r["deviation_linear"], "--", label="linear model")
            axes[k].axvspan(t0, t1, color="0.9")
            axes[k].set_title(f"{label}: C_e {ce:g}, sigma {r['sigma_linear']:+.2f} vs {r['envelope_rate_nonlinear']:+.2f}",
                              fontsize=9)
            axes[k].set_xlabel("time [s]")
            progress(k + 1, len(VALIDATION), "points")
        axes[0].set_ylabel("largest master deviation")
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        save_figure_atomic(fig, os.path.join(args.out, "validation.png"), dpi=110)
        plt.close(fig)
        results["validation"] = checks
        print("[5/6] wave-variable channel with passivity control, experiment 3", file=sys.stderr)
        results["wave"] = run_wave_cases(args.out)
    print("[6/6] writing results", file=sys.stderr)
    results["wall_time_s"] = time.perf_counter() - start
    write_text_atomic(os.path.join(args.out, "results.json"), json.dumps(results, indent=2) + "\n")
    print(f"largest C_e stable at 0.1 s one-way delay: {largest:.0f} N/m" if largest else "no crossing found")
    if max_length:
        forces = {k: np.round(v["final_distal_forces_N"], 2).tolist() for k, v in max_length.items()}
        print(f"experiment 1 with the slave at that C_e and 0.1 s: final distal cable forces {forces} N")
    check = results["autodiff_check"]
    print(f"assembled linear model vs AutoDiffXd Jacobian of the whole diagram ({check['ticks']} ticks): "
          f"largest relative mismatch {check['max_relative_mismatch']:.1e}")
    for c in results.get("validation", []):
        print(f"  {c['label']:<17} sigma linear {c['sigma_linear']:+.3f} 1/s, nonlinear {c['envelope_rate_nonlinear']:+.3f} 1/s")
    for c in results.get("wave", []):
        print(f"  wave {c['label']:<22} stable {c['stable']}, min energy {c['min_observed_energy_J']:.2e} J, "
              f"felt mass {c['felt_mass_kg']:.0f} kg, contact stiffness {c['felt_stiffness_N_per_m']:.0f} N/m, "
              f"drift {c['position_drift_rad']:.3f} rad, obstacle direction error {c['obstacle_direction_error_deg']:.1f} deg")
    print(f"passive wall stiffness: {walls['local_2500Hz_N_per_m']:.0f} N/m locally, "
          f"{walls['over_link_26Hz_N_per_m']:.0f} N/m over the link")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
