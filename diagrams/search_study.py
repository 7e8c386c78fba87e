"""Actor-critic search with the Tendril's endoscope camera (4.1).

Planar study (4.1.5: 10 runs from each of the 15 states, 1500 iterations, alpha 0.1, beta 0.3,
gamma 0.95): the averaged policy as Table 4.1 (CSV and Markdown) and as Fig. 4.2 (states as
robot pictures, arrows shaded by probability), plus the 15 endoscope views. Spatial study
(4.1.6: 135 states, 5 random starts, 2000 iterations, beta 0.2): theta convergence with a
one-standard-deviation band (Fig. 4.4). Learning rates (4.1.7, Figs. 4.5, 4.6). Obstacles: a
virtual one (a forbidden state) and a physical slab. Beyond the dissertation: the centring
feature on a finer grid where several neighbouring states see the goal. Writes
out/search/*.png, table_4_1.csv/.md, results.json, and diagrams/search_scene.svg.

    python diagrams/search_study.py [--quick] [--out out/search] [--meshcat]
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

from continuum_drake.outputs import save_figure_atomic, write_text_atomic  # noqa: E402
from continuum_drake.search import (  # noqa: E402
    SearchProblem,
    learning_rate_study,
    occupancy,
    planar_study,
    spatial_study,
)
from continuum_drake.tendril import Box  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SLAB = Box(size=(0.05, 0.4, 0.3), center=(-0.2, 0.0, 0.3))
"""A physical obstacle just left of the straight proximal section."""
THETA_NAMES = ("theta_1 (dI_avg)", "theta_2 (dS_obj)", "theta_3 (B)")


def progress(label):
    print(f"  {label}", file=sys.stderr, flush=True)


def table_4_1(problem, policy):
    """Rows: actions; columns: states S1..S15; entries: percent (Table 4.1's form)."""
    header = ["action"] + [f"S{s + 1}" for s in range(problem.num_states)]
    rows = [[name] + [f"{100 * p:.1f}" for p in policy[:, a]] for a, name in enumerate(problem.action_names)]
    csv = "\n".join(",".join(r) for r in [header] + rows) + "\n"
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    return csv, "\n".join(md) + "\n"


def plot_policy(problem, policy, path, title):
    """Fig. 4.2: each state a small robot picture on a (proximal, distal) grid; arrows to the
    neighbouring states shaded by the action's probability, a ring for staying."""
    bend_dofs = [i for i, d in enumerate(problem.dofs) if d.kind == "bend"]
    rows, cols = (len(problem.dofs[i].values_deg) for i in bend_dofs)
    fig, ax = plt.subplots(figsize=(2.2 * cols, 2.2 * rows))
    cmap = matplotlib.colors.LinearSegmentedColormap.from_list(
        "likelihood", plt.get_cmap("Reds")(np.linspace(0.25, 1.0, 64)))
    quality = problem.state_features[:, 1]
    for s in range(problem.num_states):
        r, c = problem.states[s]
        x0, y0 = 3.0 * c, -3.0 * r
        points = problem.backbone(s)
        scale = 1.6 / 1.25
        blocked = s in problem.blocked
        face = "#dddddd" if blocked else ("#fff3c0" if problem.sees_goal(s) else "white")
        ax.add_patch(plt.Rectangle((x0 - 1.3, y0 - 1.1), 2.6, 2.4, facecolor=face, edgecolor="0.6", lw=0.8))
        ax.plot(x0 + scale * points[:, 0], y0 - 0.9 + scale * points[:, 2], color="k", lw=1.6)
        goal = problem.scene.goal
        ax.add_patch(plt.Circle((x0 + scale * goal[0], y0 - 0.9 + scale * goal[2]), 0.1, color="tab:blue"))
        for box in problem.scene.obstacles:
            (bx, _, bz), (sx, _, sz) = box.center, box.size
            ax.add_patch(plt.Rectangle((x0 + scale * (bx - sx / 2), y0 - 0.9 + scale * (bz - sz / 2)),
                                       scale * sx, scale * sz, color="saddlebrown"))
        ax.text(x0 - 1.2, y0 + 1.05, f"S{s + 1}" + (f"  S_obj {quality[s]:.2f}" if quality[s] > 0 else ""),
                fontsize=7, va="top")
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
            ax.annotate("", xy=(x0 + 0.55 * dx + offset[0], y0 + 0.55 * dy + offset[1]),
                        xytext=(x0 + 0.38 * dx + offset[0], y0 + 0.38 * dy + offset[1]),
                        arrowprops=dict(arrowstyle="-|>", color=color, lw=2.0))
    ax.set_xlim(-1.6, 3.0 * (cols - 1) + 1.6)
    ax.set_ylim(-3.0 * (rows - 1) - 1.4, 1.4)
    ax.set_aspect("equal")
    ax.axis("off")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    fig.colorbar(sm, ax=ax, shrink=0.6, label="probability (grey: < 0.5%)")
    names = [problem.dofs[i].name for i in bend_dofs]
    ax.set_title(f"{title}\nrows: {names[0]} bend, columns: {names[1]} bend; yellow: sees the goal; grey: blocked", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_views(problem, path):
    n = problem.num_states
    cols = 5
    fig, axes = plt.subplots(int(np.ceil(n / cols)), cols, figsize=(2.4 * cols, 2.0 * np.ceil(n / cols)))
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
    ax.set_ylabel("theta")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_rates(means, key, path):
    """Figs. 4.5 / 4.6: each theta's mean history for each learning-rate value."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    values = [v for (k, v) in means if k == key]
    cmap = plt.get_cmap("plasma")
    for i, value in enumerate(values):
        history = means[(key, value)]
        for f, ax in enumerate(axes):
            ax.plot(history[:, f], color=cmap(i / max(1, len(values) - 1) * 0.9), label=f"{key} = {value:g}")
    for f, ax in enumerate(axes):
        ax.set_title(THETA_NAMES[f], fontsize=10)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    other = "beta = 0.2" if key == "alpha" else "alpha = 0.1"
    fig.suptitle(f"Impact of {key} on convergence ({other}; mean of the samples)", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_centring(problem, occupied, path):
    fig, ax = plt.subplots(figsize=(7, 3.4))
    seen = np.nonzero(problem.sees_goal_mask)[0]
    x = np.arange(len(seen))
    for k, (label, occ) in enumerate(occupied.items()):
        ax.bar(x + 0.4 * (k - 0.5), occ[seen], width=0.4, label=label)
    ax.set_xticks(x, [f"S{s + 1}\nV={problem.view_quality()[s]:.2f}" for s in seen], fontsize=8)
    ax.set_ylabel("occupancy after 200 steps")
    ax.set_title("Finer planar grid: where the learned policy settles (V = S_obj x centring)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def into_goal_probability(problem, policy):
    """For each non-seeing state next to a seeing one: probability of stepping into a seeing state."""
    sees = problem.sees_goal_mask
    out = {}
    for s in problem.start_states():
        into = [a for a in range(problem.num_actions)
                if problem.valid[s, a] and not problem.is_stay[a] and sees[problem.next_state[s, a]]]
        if not sees[s] and into:
            out[f"S{s + 1}"] = float(policy[s, into].sum())
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (for the tests)")
    parser.add_argument("--out", default="out/search")
    parser.add_argument("--meshcat", action="store_true", help="show the planar states in Meshcat")
    args = parser.parse_args(argv)
    out = args.out
    os.makedirs(out, exist_ok=True)
    results = {}
    total = time.perf_counter()

    progress("[1/6] planar study (Table 4.1, Fig. 4.2)")
    t0 = time.perf_counter()
    planar = SearchProblem.planar()
    runs, iterations = (2, 1500) if args.quick else (10, 1500)
    result = planar_study(runs_per_state=runs, iterations=iterations, problem=planar)
    results["planar_study_wall_s"] = time.perf_counter() - t0
    csv, md = table_4_1(planar, result.policy)
    write_text_atomic(os.path.join(out, "table_4_1.csv"), csv)
    write_text_atomic(os.path.join(out, "table_4_1.md"), md)
    plot_policy(planar, result.policy, os.path.join(out, "fig_4_2_planar_policy.png"),
                f"Planar search policy ({len(result.starts)} runs x {iterations} iterations, averaged)")
    plot_views(planar, os.path.join(out, "planar_views.png"))
    sees = planar.sees_goal_mask
    stay = result.policy[:, planar.is_stay].sum(axis=1)
    results["planar"] = {
        "goal_seeing_states": {f"S{s + 1}": planar.features(s)[1] for s in np.nonzero(sees)[0]},
        "into_goal_probability": into_goal_probability(planar, result.policy),
        "max_boundary_probability": float(result.policy[~planar.valid].max()),
        "stay_probability": {f"S{s + 1}": float(stay[s]) for s in np.nonzero(sees)[0]},
        "theta_mean": result.theta.mean(axis=0).tolist(),
        "theta_std": result.theta.std(axis=0).tolist(),
    }

    progress("[2/6] spatial study (Fig. 4.4)")
    spatial = SearchProblem.spatial()
    sp = spatial_study(problem=spatial, iterations=500 if args.quick else 2000)
    plot_convergence(sp.theta_history, os.path.join(out, "fig_4_4_spatial_theta.png"),
                     f"Spatial search (135 states): theta over {len(sp.starts)} runs, mean +- 1 std")
    results["spatial"] = {"goal_seeing_states": int(spatial.sees_goal_mask.sum()),
                          "theta_mean": sp.theta.mean(axis=0).tolist(), "theta_std": sp.theta.std(axis=0).tolist()}

    progress("[3/6] learning rates (Figs. 4.5, 4.6)")
    means = learning_rate_study(spatial, samples=2 if args.quick else 10, iterations=300 if args.quick else 2000)
    plot_rates(means, "alpha", os.path.join(out, "fig_4_5_alpha.png"))
    plot_rates(means, "beta", os.path.join(out, "fig_4_6_beta.png"))
    results["learning_rates_final_theta"] = {f"{k}={v:g}": m[-1].tolist() for (k, v), m in means.items()}

    progress("[4/6] obstacles")
    virtual = SearchProblem.planar(forbidden_states=[3])
    physical = SearchProblem.planar(obstacles=[SLAB])
    for name, problem in (("virtual_forbid_S4", virtual), ("physical_slab", physical)):
        policy = planar_study(runs_per_state=runs, problem=problem).policy
        plot_policy(problem, policy, os.path.join(out, f"policy_{name}.png"), f"Planar policy with obstacle: {name}")
        reachable = problem.start_states()
        results[name] = {"blocked_states": [f"S{s + 1}" for s in sorted(problem.blocked)],
                         "max_invalid_probability": float(policy[reachable][~problem.valid[reachable]].max()),
                         "into_goal_probability": into_goal_probability(problem, policy)}

    progress("[5/6] beyond: the centring feature")
    occupied = {}
    for label, centre in (("S_obj only (4.1.4)", False), ("with centring feature and reward", True)):
        problem = SearchProblem.planar_fine(centre_feature=centre)
        policy = planar_study(runs_per_state=3 if args.quick else 10, problem=problem).policy
        occupied[label] = occupancy(problem, policy, steps=200)
    plot_centring(problem, occupied, os.path.join(out, "centring_occupancy.png"))
    quality = problem.view_quality()
    results["centring"] = {label: {"expected_view_quality": float(occ @ quality),
                                   "occupancy_of_best_view": float(occ[np.argmax(quality)])}
                           for label, occ in occupied.items()}
    results["centring"]["best_view"] = problem.state_name(int(np.argmax(quality)))

    progress("[6/6] block diagram and Meshcat")
    try:
        from continuum_drake.visualization import save_diagram_svg

        save_diagram_svg(planar.scene.diagram, os.path.join(HERE, "search_scene.svg"))
    except RuntimeError as e:
        print(f"  block diagram skipped: {e}", file=sys.stderr)
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        from continuum_drake.tendril import TendrilScene

        meshcat = StartMeshcat()
        scene = TendrilScene(meshcat=meshcat)
        print(f"Meshcat: {meshcat.web_url()} (cycling through the 15 planar states)")
        for s in range(planar.num_states):
            scene.publish(planar.joint_positions(s))
            time.sleep(1.0)

    results["total_wall_s"] = time.perf_counter() - total
    write_text_atomic(os.path.join(out, "results.json"), json.dumps(results, indent=2))
    p = results["planar"]
    print(f"planar: goal-seeing states {p['goal_seeing_states']}")
    print(f"planar: probability into a goal-seeing state from its neighbours {p['into_goal_probability']}")
    print(f"planar: largest probability of a boundary-crossing action {p['max_boundary_probability']:.4f}")
    print(f"planar: theta mean {np.round(p['theta_mean'], 3).tolist()} (study {results['planar_study_wall_s']:.1f} s)")
    print(f"spatial: theta mean {np.round(results['spatial']['theta_mean'], 3).tolist()} "
          f"+- {np.round(results['spatial']['theta_std'], 3).tolist()}")
    for label, r in results["centring"].items():
        if label != "best_view":
            print(f"centring: {label}: expected view quality {r['expected_view_quality']:.3f}, "
                  f"occupancy of the best view {r['occupancy_of_best_view']:.3f}")
    print(f"wrote {out}/ in {results['total_wall_s']:.1f} s")


if __name__ == "__main__":
    main()
