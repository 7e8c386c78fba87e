"""The PCC plant against rod theory (``continuum_drake.experiments.rod_validation``, settings
``RodStudy``): the exact elastica, Euler-Bernoulli's frequencies and PyElastica.

Writes under out/rod_theory/: statics.png (tip error against the elastica over the segment count,
log-log, per load case and joint placement), shapes.png (the elastica and the chains under the
rod's weight), frequencies.png (the first three bending frequencies' errors), dynamics.png (the
tip in time under a step end moment and in free vibration after its release, PCC chains and
PyElastica), summary.json (errors, observed orders, wall times, the stiffness fitted to the
PyElastica log) and run.json; prints the tables.

    python diagrams/rod_theory.py [--out out/rod_theory] [--quick] [--config FILE.yaml]
        [--print-config]
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum_drake.experiments.rod_validation import (  # noqa: E402
    LOAD_CASES,
    SLENDER_ROD,
    SOFT_ROD,
    RodStudy,
    cantilever_errors,
    frequency_errors,
    load_vectors,
    observed_order,
    rod_to_pcc_coordinates,
    simulate_pcc_step,
    simulate_pyelastica_step,
)
from continuum_drake.experiments.scripting import (
    add_run_arguments,
    finish_run,
    records_runs,
    settings_from,
)  # noqa: E402
from continuum_drake.identification import identify_section_parameters  # noqa: E402
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.rod_theory import bending_stiffness, elastica_cantilever, pcc_static_shape  # noqa: E402
from continuum_drake.validation import validate_config  # noqa: E402

STYLE = {"base": dict(marker="o", ls="--"), "midpoint": dict(marker="s", ls="-")}


def slope_guides(ax, n, start):
    for order, label in ((1, "order 1"), (2, "order 2")):
        ax.plot(n, start * (n[0] / n) ** order, color="0.75", lw=0.8, ls=":")
        ax.annotate(label, (n[-1], start * (n[0] / n[-1]) ** order), fontsize=7, color="0.5")


def run_statics(settings, say):
    n = np.array(settings.segments)
    results = {}
    fig, axes = plt.subplots(1, len(LOAD_CASES), figsize=(4 * len(LOAD_CASES), 3.8), sharey=True)
    for ax, case in zip(axes, LOAD_CASES):
        results[case.name] = {}
        for placement in settings.placements:
            errors, tip = cantilever_errors(SLENDER_ROD, case, placement, settings.segments)
            orders = observed_order(n, errors) if len(n) > 1 else np.array([])
            results[case.name][placement] = {
                "segments": n.tolist(),
                "tip_error_fraction_of_L": errors.tolist(),
                "observed_order": orders.tolist(),
                "elastica_tip_m": tip.tolist(),
            }
            ax.loglog(n, errors, label=f"{placement} joints", **STYLE[placement])
            say(
                f"statics {case.name:26s} {placement:8s} "
                + "  ".join(f"{x:.2e}" for x in errors)
                + "  order "
                + " ".join(f"{p:.2f}" for p in orders)
            )
        slope_guides(
            ax, n, max(r["tip_error_fraction_of_L"][0] for r in results[case.name].values())
        )
        ax.set_title(case.name.replace("_", " "), fontsize=9)
        ax.set_xlabel("segments per section")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("tip error against the elastica [fraction of L]")
    axes[0].legend(fontsize=8)
    fig.suptitle("Cantilever statics, rod of w L^3 / EI = 6 (exact elastica by solve_bvp)")
    return fig, results


def plot_shapes(settings):
    case = LOAD_CASES[0]
    gravity, distributed, tip = load_vectors(SLENDER_ROD, case)
    elastica = elastica_cantilever(SLENDER_ROD.EI, SLENDER_ROD.length, distributed, tip)
    fig, axes = plt.subplots(
        1, len(settings.placements), figsize=(5 * len(settings.placements), 4.6), sharey=True
    )
    axes = np.atleast_1d(axes)
    for ax, placement in zip(axes, settings.placements):
        ax.plot(elastica.r[:, 0], elastica.r[:, 2], "k-", lw=2.5, label="exact elastica")
        for n in settings.segments[:3]:
            model = SLENDER_ROD.model(n, placement, gravity)
            q = pcc_static_shape(model, tip)
            points = np.vstack([[0, 0, 0], *[p for p in _chain_points(model, q)]])
            ax.plot(points[:, 0], points[:, 2], marker=".", label=f"{n} segments")
        ax.set_title(f"{placement} joints")
        ax.set_xlabel("x (across the rod, along gravity) [m]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("z (along the clamp) [m]")
    fig.suptitle("The rod under its own weight: the exact elastica and the rigid-link chains")
    return fig


def _chain_points(model, q):
    """Joint positions and segment ends, base to tip: the chain's polyline."""
    ends = model.backbone_points(q)[1:]
    joints = model.joint_positions(q)
    points = []
    for j in range(model.num_segments):
        if model.joint_placement == "midpoint":
            points.append(joints[j])
        points.append(ends[j])
    return points


def run_frequencies(settings, say):
    n = np.array(settings.segments)
    results = {}
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
    for placement in settings.placements:
        errors = frequency_errors(SLENDER_ROD, placement, settings.segments)
        results[placement] = {"segments": n.tolist(), "relative_error": errors.tolist()}
        for mode, ax in enumerate(axes):
            valid = ~np.isnan(errors[:, mode])
            ax.loglog(
                n[valid],
                np.abs(errors[valid, mode]),
                label=f"{placement} joints",
                **STYLE[placement],
            )
            say(
                f"frequency mode {mode + 1} {placement:8s} "
                + "  ".join(f"{x:+.2e}" for x in errors[:, mode])
            )
    for mode, ax in enumerate(axes):
        ax.set_title(f"bending mode {mode + 1}")
        ax.set_xlabel("segments per section")
        ax.grid(alpha=0.3, which="both")
        slope_guides(ax, n, 0.3)
    axes[0].set_ylabel("|frequency error| against Euler-Bernoulli")
    axes[0].legend(fontsize=8)
    fig.suptitle("Cantilever bending frequencies (slender rod, no gravity)")
    return fig, results


def run_dynamics(settings, say):
    rod, moment = SOFT_ROD, settings.end_moment * SOFT_ROD.EI / SOFT_ROD.length
    release = settings.duration / 2
    runs = []
    for n in settings.dynamic_segments:
        t, tip, wall = simulate_pcc_step(
            rod, n, moment, settings.duration, "midpoint", release_time=release
        )
        runs.append((f"PCC midpoint, {n} segments", t, tip, wall, "-"))
    t, tip, wall = simulate_pcc_step(
        rod, max(settings.dynamic_segments), moment, settings.duration, "base", release_time=release
    )
    runs.append((f"PCC base, {max(settings.dynamic_segments)} segments", t, tip, wall, ":"))
    logs = {}
    for elements in settings.pyelastica_elements:
        t, tip, wall, directors = simulate_pyelastica_step(
            rod, elements, moment, settings.duration, log_period=0.01, release_time=release
        )
        runs.append((f"PyElastica, {elements} elements", t, tip, wall, "--"))
        logs[elements] = directors
    reference = runs[len(settings.dynamic_segments) - 1]  # the finest midpoint chain
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.4), sharex=True)
    results = []
    for label, t, tip, wall, style in runs:
        k = min(len(t), len(reference[1]))
        difference = float(np.abs(tip[:k] - reference[2][:k]).max() / rod.length)
        results.append(
            {
                "run": label,
                "wall_s": wall,
                "realtime_factor": settings.duration / wall,
                "max_tip_difference_to_finest_pcc_fraction_of_L": difference,
            }
        )
        say(
            f"dynamics {label:32s} {settings.duration / wall:8.1f}x real time, max tip difference "
            f"to {reference[0]}: {difference:.4f} L"
        )
        axes[0].plot(t, tip[:, 0], style, label=label)
        axes[1].plot(t, tip[:, 2], style, label=label)
    for ax, name in zip(axes, ("x", "z")):
        ax.axvline(release, color="0.6", lw=0.8)
        ax.set_ylabel(f"tip {name} [m]")
        ax.grid(alpha=0.3)
    axes[0].annotate(
        "moment released: free vibration", (release, axes[0].get_ylim()[1]), fontsize=8, va="top"
    )
    axes[1].set_xlabel("time [s]")
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle(
        f"Step end moment {settings.end_moment:g} EI/L on the soft rod (undamped), then release"
    )
    return fig, results, logs, moment


def run_fit(settings, logs, moment, say):
    elements = max(logs)
    times = np.arange(len(logs[elements])) * 0.01
    fits = []
    stiffness = bending_stiffness(SOFT_ROD.EI, SOFT_ROD.length)
    for n in settings.dynamic_segments:
        if elements % n:
            continue
        model = SOFT_ROD.model(n, "midpoint")
        q = rod_to_pcc_coordinates(model, logs[elements])
        tau = np.zeros_like(q)
        tau[np.ix_(times < settings.duration / 2, model.v_index)] = moment
        fit = identify_section_parameters(
            model, times, q, tau, fit_torque_scale=False, window=7, parameters=("k_v", "b_v")
        ).sections[0]
        fits.append(
            {
                "segments": n,
                "k_v": fit.values["k_v"],
                "k_v_half_width": fit.half_widths["k_v"],
                "b_v": fit.values["b_v"],
                "b_v_half_width": fit.half_widths["b_v"],
                "k_v_over_2EI_per_L": fit.values["k_v"] / stiffness,
            }
        )
        say(
            f"fit to PyElastica ({elements} elements), {n} segments: k_v = {fit.values['k_v']:.4g} "
            f"+- {fit.half_widths['k_v']:.2g} N m/rad ({fit.values['k_v'] / stiffness:.3f} x "
            f"2EI/L), b_v = {fit.values['b_v']:.3g} +- {fit.half_widths['b_v']:.2g}"
        )
    return fits


@records_runs
def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "rod_theory"))
    args = parser.parse_args(argv)
    try:
        settings = validate_config(settings_from(args, RodStudy, RodStudy.quick_study))
    except ValueError as error:
        parser.error(str(error))
    os.makedirs(args.out, exist_ok=True)
    say = print
    fig, statics = run_statics(settings, say)
    save_figure_atomic(fig, os.path.join(args.out, "statics.png"), dpi=120)
    save_figure_atomic(plot_shapes(settings), os.path.join(args.out, "shapes.png"), dpi=120)
    fig, frequencies = run_frequencies(settings, say)
    save_figure_atomic(fig, os.path.join(args.out, "frequencies.png"), dpi=120)
    fig, dynamics, logs, moment = run_dynamics(settings, say)
    save_figure_atomic(fig, os.path.join(args.out, "dynamics.png"), dpi=120)
    fits = run_fit(settings, logs, moment, say)
    summary = {
        "quick": settings.quick,
        "statics": statics,
        "frequencies": frequencies,
        "dynamics": dynamics,
        "fit_to_pyelastica": fits,
        "rods": {"slender": SLENDER_ROD.__dict__, "soft": SOFT_ROD.__dict__},
    }
    write_text_atomic(os.path.join(args.out, "summary.json"), json.dumps(summary, indent=2))
    finish_run(args.out, settings.quick, argv if argv is not None else sys.argv[1:], settings)
    plt.close("all")
    return summary


if __name__ == "__main__":
    main()
