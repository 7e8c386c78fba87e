"""Actor-critic search with the Tendril's endoscope camera (4.1).

Planar study (4.1.5: 10 runs from each of the 15 states, 1500 iterations, alpha 0.1, beta 0.3,
gamma 0.95): the averaged policy as Table 4.1 (CSV and Markdown) and as Fig. 4.2 (states as
robot pictures, arrows shaded by probability), plus the 15 endoscope views. Spatial study
(4.1.6: 135 states, 5 random starts, 2000 iterations, beta 0.2): theta convergence with a
one-standard-deviation band (Fig. 4.4). Learning rates (4.1.7, Figs. 4.5, 4.6). Obstacles: a
virtual one (a forbidden state) and a physical slab. Beyond the dissertation: the centring
feature on a finer grid where several neighbouring states see the goal. The studies and their
numbers are ``continuum_drake.experiments.search_studies.run_search_study`` (settings
``SearchStudy``); this script plots and writes out/search/: *.png, table_4_1.csv/.md,
results.json, search_scene.svg (the scene's block diagram), run.json, and with --meshcat
search_states.html (a replay of the 15 planar states).

    python diagrams/search_study.py [--quick] [--config FILE.yaml] [--print-config]
        [--out out/search] [--meshcat]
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

from continuum_drake.executors import make_executor  # noqa: E402
from continuum_drake.experiments.scripting import add_run_arguments, finish_run, settings_from  # noqa: E402
from continuum_drake.experiments.search_studies import (  # noqa: E402
    THETA_NAMES,
    SearchStudy,
    run_search_study,
    table_4_1,
)
from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402


def say(message):
    print(f"  {message}", file=sys.stderr, flush=True)


def plot_policy(problem, policy, path, title):
    """Fig. 4.2: each state a small robot picture on a (proximal, distal) grid; arrows to the
    neighbouring states shaded by the action's probability, a ring for staying."""
    bend_dofs = [i for i, d in enumerate(problem.dofs) if d.kind == "bend"]
    rows, cols = (len(problem.dofs[i].values_deg) for i in bend_dofs)
    fig, ax = plt.subplots(figsize=(2.2 * cols, 2.2 * rows))
    cmap = matplotlib.colors.LinearSegmentedColormap.from_list(
        "likelihood", plt.get_cmap("Reds")(np.linspace(0.25, 1.0, 64))
    )
    quality = problem.state_features[:, 1]
    for s in range(problem.num_states):
        r, c = problem.states[s]
        x0, y0 = 3.0 * c, -3.0 * r
        points = problem.backbone(s)
        scale = 1.6 / 1.25
        blocked = s in problem.blocked
        face = "#dddddd" if blocked else ("#fff3c0" if problem.sees_goal(s) else "white")
        ax.add_patch(
            plt.Rectangle((x0 - 1.3, y0 - 1.1), 2.6, 2.4, facecolor=face, edgecolor="0.6", lw=0.8)
        )
        ax.plot(x0 + scale * points[:, 0], y0 - 0.9 + scale * points[:, 2], color="k", lw=1.6)
        goal = problem.scene.goal
        ax.add_patch(
            plt.Circle((x0 + scale * goal[0], y0 - 0.9 + scale * goal[2]), 0.1, color="tab:blue")
        )
        for box in problem.scene.obstacles:
            (bx, _, bz), (sx, _, sz) = box.center, box.size
            ax.add_patch(
                plt.Rectangle(
                    (x0 + scale * (bx - sx / 2), y0 - 0.9 + scale * (bz - sz / 2)),
                    scale * sx,
                    scale * sz,
                    color="saddlebrown",
                )
            )
        ax.text(
            x0 - 1.2,
            y0 + 1.05,
            f"S{s + 1}" + (f"  S_obj {quality[s]:.2f}" if quality[s] > 0 else ""),
            fontsize=7,
            va="top",
        )
        if blocked:  # the robot cannot be here: its policy row means nothing
            continue
        stay = policy[s, problem.is_stay].sum()
        if stay > 0.005:
            ax.add_patch(plt.Circle((x0, y0), 1.05, fill=False, color=cmap(stay), lw=3))
        for a in range(problem.num_actions):
            target = problem.next_state[s, a]
            if problem.is_stay[a] or not problem.valid[s, a]:
                continue
            tr, tc = problem.states[target]
            dx, dy = 3.0 * (tc - c), -3.0 * (tr - r)
            p = policy[s, a]
            color = cmap(p) if p >= 0.005 else "0.8"
            offset = np.array([-dy, dx]) / np.hypot(dx, dy) * 0.18  # two-way arrows side by side
            ax.annotate(
                "",
                xy=(x0 + 0.55 * dx + offset[0], y0 + 0.55 * dy + offset[1]),
                xytext=(x0 + 0.38 * dx + offset[0], y0 + 0.38 * dy + offset[1]),
                arrowprops=dict(arrowstyle="-|>", color=color, lw=2.0),
            )
    ax.set_xlim(-1.6, 3.0 * (cols - 1) + 1.6)
    ax.set_ylim(-3.0 * (rows - 1) - 1.4, 1.4)
    ax.set_aspect("equal")
    ax.axis("off")
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color="k", lw=1.6, label="robot (side view)"),
        Line2D([], [], color="tab:blue", marker="o", ls="", ms=7, label="goal"),
        Line2D(
            [],
            [],
            color=cmap(0.8),
            marker="o",
            ls="",
            ms=11,
            mfc="none",
            mew=2.5,
            label="ring: probability of staying",
        ),
        Line2D(
            [],
            [],
            color=cmap(0.8),
            marker=">",
            ls="-",
            lw=2,
            label="arrow: probability of moving there",
        ),
    ]
    if problem.scene.obstacles:
        handles.append(
            Line2D([], [], color="saddlebrown", marker="s", ls="", ms=8, label="obstacle")
        )
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=len(handles),
        fontsize=8,
        frameon=False,
    )
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    fig.colorbar(sm, ax=ax, shrink=0.6, label="probability (grey: < 0.5%)")
    names = [problem.dofs[i].name for i in bend_dofs]
    ax.set_title(
        f"{title}\nrows: {names[0]} bend, columns: {names[1]} bend; yellow: sees the goal; "
        "grey: blocked",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_views(problem, path):
    n = problem.num_states
    cols = 5
    fig, axes = plt.subplots(
        int(np.ceil(n / cols)), cols, figsize=(2.4 * cols, 2.0 * np.ceil(n / cols))
    )
    for s, ax in enumerate(axes.flat):
        ax.axis("off")
        if s < n:
            ax.imshow(problem.images[s])
            I, S = problem.features(s)
            ax.set_title(f"S{s + 1}: I {I:.3f}, S_obj {S:.2f}", fontsize=7)
    fig.suptitle("Endoscope views (RgbdSensor + RenderEngineVtk)", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)


def plot_convergence(history, path, title):
    """Fig. 4.4: mean theta over runs with a one-standard-deviation band."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    t = np.arange(history.shape[1])
    for f, name in enumerate(THETA_NAMES[: history.shape[2]]):
        mean, std = history[:, :, f].mean(axis=0), history[:, :, f].std(axis=0)
        ax.plot(t, mean, label=name)
        ax.fill_between(t, mean - std, mean + std, alpha=0.25)
    ax.set_xlabel("iteration")
    ax.set_ylabel("policy weight theta [dimensionless]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, title="mean +- 1 std", title_fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_rates(means, key, other, path):
    """Figs. 4.5 / 4.6: each theta's mean history for each learning-rate value (``other``: the
    fixed rate, e.g. "beta = 0.2")."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    values = [v for (k, v) in means if k == key]
    cmap = plt.get_cmap("plasma")
    for i, value in enumerate(values):
        history = means[(key, value)]
        for f, ax in enumerate(axes):
            ax.plot(
                history[:, f],
                color=cmap(i / max(1, len(values) - 1) * 0.9),
                label=f"{key} = {value:g}",
            )
    for f, ax in enumerate(axes):
        ax.set_title(THETA_NAMES[f], fontsize=10)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean theta [dimensionless]")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Impact of {key} on convergence ({other}; mean of the samples)", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_centring(problem, occupied, steps, path):
    fig, ax = plt.subplots(figsize=(7, 3.6))
    seen = np.nonzero(problem.sees_goal_mask)[0]
    x = np.arange(len(seen))
    for k, (label, occ) in enumerate(occupied.items()):
        ax.bar(x + 0.4 * (k - 0.5), occ[seen], width=0.4, label=label)
    ax.set_xticks(x, [f"S{s + 1}\nV={problem.view_quality()[s]:.2f}" for s in seen], fontsize=8)
    ax.set_xlabel("goal-seeing state (V: view quality S_obj x centring)")
    ax.set_ylabel(f"occupancy after {steps} steps\n[probability]")
    ax.set_title("Finer planar grid: where the learned policy settles", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def save_states_replay(problem, path):
    """A self-contained Meshcat page cycling through the planar states (one per second)."""
    from continuum_drake.tendril import TendrilScene
    from continuum_drake.visualization import offline_meshcat, save_static_html

    meshcat = offline_meshcat()
    scene = TendrilScene(meshcat=meshcat)
    meshcat.StartRecording(frames_per_second=1.0, set_visualizations_while_recording=False)
    for s in range(problem.num_states):
        scene.context.SetTime(float(s))
        scene.publish(problem.joint_positions(s))
    meshcat.StopRecording()
    meshcat.PublishRecording()
    save_static_html(meshcat, path)


def rounded(mapping, digits=3):
    return {k: round(v, digits) for k, v in mapping.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser, os.path.join("out", "search"), bag=False)  # kinematic episodes
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="also save a Meshcat replay of the planar states (search_states.html)",
    )
    parser.add_argument(
        "--executor",
        default="in-process",
        help="where the study's 17 cases run: in-process, processes[:N] (local workers) or a Dask "
        "scheduler address such as tcp://host:8786 (default in-process)",
    )
    args = parser.parse_args(argv)
    try:
        settings = settings_from(args, SearchStudy, SearchStudy.quick_study)
    except ValueError as error:
        parser.error(str(error))
    try:
        executor = make_executor(args.executor)
    except (ValueError, OSError) as error:
        parser.error(f"--executor: {error}")
    out = args.out
    os.makedirs(out, exist_ok=True)
    start = time.perf_counter()

    try:
        run = run_search_study(settings, progress=say, executor=executor)
    finally:
        executor.close()
    results, planar, spatial = run.results, run.planar, run.spatial

    say("figures, tables and block diagram")
    csv, md = table_4_1(planar.problem, planar.policy)
    write_text_atomic(os.path.join(out, "table_4_1.csv"), csv)
    write_text_atomic(os.path.join(out, "table_4_1.md"), md)
    plot_policy(
        planar.problem,
        planar.policy,
        os.path.join(out, "fig_4_2_planar_policy.png"),
        f"Planar search policy ({len(planar.starts)} runs x {settings.planar_iterations} "
        "iterations, averaged)",
    )
    plot_views(planar.problem, os.path.join(out, "planar_views.png"))
    plot_convergence(
        spatial.theta_history,
        os.path.join(out, "fig_4_4_spatial_theta.png"),
        f"Spatial search ({spatial.problem.num_states} states): theta over "
        f"{len(spatial.starts)} runs",
    )
    plot_rates(
        run.rates,
        "alpha",
        f"beta = {settings.spatial_beta:g}",
        os.path.join(out, "fig_4_5_alpha.png"),
    )
    plot_rates(
        run.rates,
        "beta",
        f"alpha = {settings.spatial_alpha:g}",
        os.path.join(out, "fig_4_6_beta.png"),
    )
    for name, (problem, policy) in run.obstacles.items():
        plot_policy(
            problem,
            policy,
            os.path.join(out, f"policy_{name}.png"),
            f"Planar policy with obstacle: {name}",
        )
    plot_centring(
        run.centring_problem,
        run.occupancy,
        settings.centring_steps,
        os.path.join(out, "centring_occupancy.png"),
    )
    try:
        from continuum_drake.visualization import save_diagram_svg

        save_diagram_svg(planar.problem.scene.diagram, os.path.join(out, "search_scene.svg"))
    except RuntimeError as e:
        print(f"  block diagram skipped: {e}", file=sys.stderr)
    replay = None
    if args.meshcat:
        say("Meshcat replay of the planar states")
        replay = os.path.join(out, "search_states.html")
        save_states_replay(planar.problem, replay)

    write_text_atomic(os.path.join(out, "results.json"), json.dumps(results, indent=2))
    finish_run(out, settings.quick, argv if argv is not None else sys.argv[1:], settings)
    p = results["planar"]
    print(
        "planar: goal-seeing states and their S_obj (goal size in the image, 0-1) "
        f"{rounded(p['goal_seeing_states'])}"
    )
    print(
        "planar: probability into a goal-seeing state from its neighbours "
        f"{rounded(p['into_goal_probability'])}"
    )
    print(
        "planar: largest probability of a boundary-crossing action "
        f"{p['max_boundary_probability']:.4f}"
    )
    print(
        f"planar: theta mean {np.round(p['theta_mean'], 3).tolist()} (study "
        f"{results['planar_study_wall_s']:.1f} s)"
    )
    print(
        f"spatial: theta mean {np.round(results['spatial']['theta_mean'], 3).tolist()} "
        f"+- {np.round(results['spatial']['theta_std'], 3).tolist()}"
    )
    for label, r in results["centring"].items():
        if label != "best_view":
            print(
                f"centring: {label}: expected view quality {r['expected_view_quality']:.3f}, "
                f"occupancy of the best view {r['occupancy_of_best_view']:.3f}"
            )
    if replay is not None:
        print(f"Meshcat replay of the planar states: {replay}")
    print(f"wrote {out}/ in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
