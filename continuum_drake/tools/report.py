"""The reproduction report: ``out/report/index.html`` from the ``diagrams/`` scripts' results.

For each dissertation figure and table, the project's figure, the dissertation's claim in one
sentence, the project's measured number and whether the claim holds; then the results that go
beyond the dissertation. Every number is read from a file a ``diagrams/`` script wrote under
``out/`` (``make reproduce`` runs them all at full length first); a result that has not been
produced is shown as "not run", never guessed. The report builds from whatever ``out/`` holds: a
missing file, or a file without the keys, rows or values a claim reads (a ``--quick`` run, an
older script, a truncated file), makes that row "not run" ("not run (incomplete: ...)").

Provenance: each row's files live in one ``out/`` subdirectory (its figures' directory:
teleoperation/, pcc/, estimator/, delay_stability/, kmf/, search/), whose ``run.json``
(written by ``continuum_drake.experiments.provenance``) says quick or full, date and commit;
every row shows it. Only a full run gets a verdict: a quick run's row reads "quick run: no
verdict", and a row whose subdirectory has no valid ``run.json`` reads "unknown provenance: no
verdict", whatever its numbers say. Images are copied next to the page, so it opens from disk
without a server.

    python -m continuum_drake.tools.report [--out out]
"""

import argparse
import csv
import html
import json
import os
import shutil
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from continuum_drake.outputs import write_text_atomic


@dataclass(frozen=True)
class Claim:
    """One row: ``ref`` (e.g. "Fig. 2.9"), the dissertation's ``claim``, the project's
    ``figures`` (paths under out/), and ``measure(out) -> (text, holds)`` (holds None: no
    verdict)."""

    ref: str
    claim: str
    figures: tuple
    measure: object
    beyond: bool = False

    @property
    def source(self) -> str:
        """The out/ subdirectory holding the claim's files (its figures' directory), whose run.json
        gives the row's provenance."""
        return self.figures[0].split("/")[0]


class Missing(Exception):
    """A result file a claim needs has not been written (its script has not run)."""


# Reading a file that lacks what a measure needs (a --quick run, an older script, a truncated or
# hand-edited file) raises one of these; the row is then "not run (incomplete: ...)", never a crash.
INCOMPLETE = (
    KeyError,
    IndexError,
    ValueError,
    TypeError,
    AttributeError,
    ArithmeticError,
    RecursionError,  # a file nested too deep for json (hand-made or hostile)
    csv.Error,
)


def _read(out, path, parse):
    full = os.path.join(out, path)
    if not os.path.exists(full):
        raise Missing(path)
    with open(full) as f:
        return parse(f)


def _json(out, path):
    return _read(out, path, json.load)


def _csv(out, path):
    return _read(out, path, lambda f: list(csv.DictReader(f)))


def _joints(out, slug):
    return {
        row["joint"]: float(row["q_final_rad"]) for row in _csv(out, f"pcc/{slug}_steady_state.csv")
    }


# ----- measures ----------------------------------------------------------------------------
def _max_length(out):
    s = _json(out, "teleoperation/max_length_summary.json")
    f = min(s["final_distal_forces_N"])
    return (
        f"smallest distal cable force beyond l_max: {s['min_force_when_5mm_beyond_N']:.2f} N; at "
        f"the end {f:.2f} N",
        f > 3.0,
    )


def _known_obstacle(out):
    s = _json(out, "teleoperation/known_obstacle_summary.json")
    holds = (
        s["force_while_u_nonpositive_N"] < 0.1
        and s["cable1_max_N"] < 0.1
        and s["cable3_max_N"] < 0.1
    )
    return (
        f"force while u <= 0: {s['force_while_u_nonpositive_N']:.3f} N; cables 1, 3 at most "
        f"{s['cable1_max_N']:.3f}, {s['cable3_max_N']:.3f} N"
    ), holds


def _unknown_obstacle(out):
    s = _json(out, "teleoperation/unknown_obstacle_delay100ms_summary.json")
    e = s["obstacle_direction_error_deg"]
    return (
        f"obstacle direction error {e:.1f} deg at 0.1 s one-way delay; contact force fraction "
        f"{s['contact_force_fraction']:.2f}",
        e < 15,
    )


def _estimator(out):
    rows = [
        r
        for r in _csv(out, "estimator/errors.csv")
        if r["method"] == "joint" and r["category"] != "dynamic"
    ]
    error = lambda r: max(float(r["mid_error_rad"]), float(r["tip_error_rad"]))  # noqa: E731
    # The estimator assumes the minimum-energy (equal torque per section) distribution; S shapes
    # inside a section come from unequal torques and are not observable from the section bends.
    s_shape = [r for r in rows if "S" in r["case"] or r["category"] == "under-actuated S"]
    uniform = [r for r in rows if r not in s_shape]
    worst, unobservable = max(map(error, uniform)), max(map(error, s_shape))
    return (
        f"joint method, largest mid/tip orientation error: {worst:.1e} rad over "
        f"{len(uniform) // 2} equal-torque cases; {unobservable:.2f} rad for in-section S "
        "shapes (unobservable)"
    ), worst < 1e-6


def _exp1(out):
    q = _joints(out, "exp1")
    return (
        f"distal u sum {q['u3'] + q['u4']:.2f} rad, proximal u sum {q['u1'] + q['u2']:.3f} "
        "rad (reactionary)",
        q["u1"] + q["u2"] < 0 < q["u3"] + q["u4"],
    )


def _exp2_3(out):
    q2, q3 = _joints(out, "exp2"), _joints(out, "exp3")
    d = max(abs(q2[f"u{j}"] - q3[f"v{j}"]) for j in range(1, 5))
    return f"u response of exp. 2 equals v response of exp. 3 within {d:.1e} rad", d < 1e-6


def _exp4(out):
    q = _joints(out, "exp4")
    p, d = q["v1"] + q["v2"], q["v3"] + q["v4"]
    return f"proximal v {p:.2f} rad, distal v {d:.2f} rad", 0 < p < d


def _exp5(out):
    q = _joints(out, "exp5")
    p, d = q["u1"] + q["u2"], q["u3"] + q["u4"]
    return f"proximal u {p:.2f} rad, distal u {d:.2f} rad (an S)", p < 0 < d


def _exp6(out):
    q = _joints(out, "exp6")
    return f"proximal v {q['v1'] + q['v2']:.2f} rad, distal u {q['u3'] + q['u4']:.2f} rad", q[
        "v1"
    ] + q["v2"] > 0 and q["u3"] + q["u4"] > 0


def _exp7(out):
    _joints(out, "exp7")
    return "proximal tip traces a closed loop (tests/experiments/test_pcc_experiments.py)", None


def _fig_3_15(out):
    a, b = _joints(out, "exp5"), _joints(out, "exp5_damped")
    d = max(abs(a[k] - b[k]) for k in a)
    return (
        f"same equilibrium within {d:.1e} rad with 3x damping; less oscillation (see figure)",
        d < 1e-5,
    )


def _table_4_1(out):
    r = _json(out, "search/results.json")["planar"]
    into = min(r["into_goal_probability"].values())
    best = max(r["stay_probability"], key=r["stay_probability"].get)
    size = max(r["goal_seeing_states"], key=r["goal_seeing_states"].get)
    holds = into > 0.75 and r["max_boundary_probability"] < 0.005 and best == size
    return (
        f"into a goal view from its neighbours >= {into:.3f}; boundary actions <= "
        f"{r['max_boundary_probability']:.4f}; most staying in {best} (best view {size})"
    ), holds


def _fig_4_4(out):
    r = _json(out, "search/results.json")["spatial"]
    t = r["theta_mean"]
    return f"theta = ({t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}) for (dI, dS, B)", t[2] < 0 and t[1] > t[
        0
    ] > 0


def _rates(key):
    def measure(out):
        r = _json(out, "search/results.json")["learning_rates_final_theta"]
        values = {k: v for k, v in r.items() if k.startswith(key + "=")}
        ordered = sorted(values, key=lambda k: float(k.split("=")[1]))
        magnitudes = [abs(values[k][2]) for k in ordered]
        text = ", ".join(f"{k}: theta_3 {values[k][2]:.1f}" for k in ordered)
        return text, bool(magnitudes[-1] > magnitudes[0]) if key == "alpha" else None

    return measure


def _kmf(mapping, path, target=None, leak=False):
    def measure(out):
        rows = [
            r
            for r in _csv(out, "kmf/results.csv")
            if r["mapping"] == mapping and r["path"] == path and (float(r["leak_Pa"]) > 0) == leak
        ]
        if not rows:
            raise Missing(f"kmf/results.csv: {mapping} {path}")
        reached = [int(r["goals_reached"]) for r in rows]
        times = [
            float(r["time_after_first_goal_s"])
            for r in rows
            if r["time_after_first_goal_s"] not in ("", "None")
        ]
        goals = int(rows[0]["goals"])
        complete = all(n == goals for n in reached)
        text = f"{np.mean(reached):.1f}/{goals} goals over {len(rows)} seeds"
        if times:
            text += f", {np.mean(times):.0f} +- {np.std(times):.0f} s after the first goal"
        holds = complete and (target is None or (times and np.mean(times) < target))
        return text, bool(holds)

    return measure


def _stability(out):
    r = _json(out, "delay_stability/results.json")
    agree = all(v["stable_linear"] == v["stable_nonlinear"] for v in r["validation"])
    exact = r["autodiff_check"]["max_relative_mismatch"]
    text = (
        f"largest C_e stable at 0.1 s: {r['largest_stable_C_e_at_0.1s']:.0f} N/m; linear and "
        f"nonlinear verdicts agree: {agree}; assembled model vs AutoDiffXd Jacobian of the whole "
        f"diagram: {exact:.0e}"
    )
    if r.get("max_length_at_that_C_e"):
        m = r["max_length_at_that_C_e"]
        text += (
            "; experiment 1 at that gain: "
            f"{min(m['with_13cm_limit']['final_distal_forces_N']):.1f} N with the virtual limit, "
            f"{max(m['slave_error_only']['final_distal_forces_N']):.2f} N from the slave "
            "error alone"
        )
    return text, agree and exact < 1e-9


def _wave(out):
    r = _json(out, "delay_stability/results.json")["wave"]
    text = "; ".join(
        f"{w['label']}: stable {w['stable']}, min energy {w['min_observed_energy_J']:.1e} J, "
        f"direction error {w['obstacle_direction_error_deg']:.1f} deg"
        for w in r
    )
    return text, all(w["stable"] and w["min_observed_energy_J"] > -1e-6 for w in r)


def _centring(out):
    r = _json(out, "search/results.json")["centring"]
    plain, centred = (v["expected_view_quality"] for k, v in r.items() if k != "best_view")
    return (
        f"expected view quality where the policy settles: {plain:.3f} -> {centred:.3f}",
        centred > plain,
    )


def _rod_theory(out):
    statics = _json(out, "rod_theory/summary.json")["statics"]
    worst_mid = min(min(v["midpoint"]["observed_order"]) for v in statics.values())
    worst_base = max(
        max(abs(p - 1) for p in v["base"]["observed_order"][-2:]) for v in statics.values()
    )
    weight = statics["weight"]["midpoint"]
    at8 = weight["tip_error_fraction_of_L"][weight["segments"].index(8)]
    return (
        f"midpoint joints: order >= {worst_mid:.2f} over every load case, tip error {at8:.2%} of L "
        f"at 8 segments; base joints within {worst_base:.2f} of order 1",
        worst_mid > 1.8 and at8 < 0.01 and worst_base < 0.15,
    )


CLAIMS = (
    Claim(
        "Fig. 2.9",
        "Beyond the maximum length the HaptOct pulls every distal cable back with a force the "
        "operator feels (about 3 N and more).",
        ("teleoperation/max_length_forces.png",),
        _max_length,
    ),
    Claim(
        "Fig. 2.10",
        "A virtual wall at u = 0 is felt only when bending into it, and only on the cable "
        "that opposes it.",
        ("teleoperation/known_obstacle_forces.png",),
        _known_obstacle,
    ),
    Claim(
        "Fig. 2.11",
        "The operator feels an unknown obstacle in the slave's workspace and can tell its "
        "direction, with the Houston-Clemson delay.",
        (
            "teleoperation/unknown_obstacle_delay100ms_forces.png",
            "teleoperation/unknown_obstacle_delay100ms_polar.png",
        ),
        _unknown_obstacle,
    ),
    Claim(
        "Figs. 3.6-3.7",
        "The minimum-energy estimator recovers the curvature distribution of each section from "
        "its bend.",
        ("estimator/errors.png", "estimator/dynamic.png"),
        _estimator,
    ),
    Claim(
        "Fig. 3.8 / Table 3.2 exp. 1",
        "A step on the distal u joints bends the distal section and the proximal section "
        "reacts the other way.",
        ("pcc/exp1_joints.png",),
        _exp1,
    ),
    Claim(
        "Figs. 3.9-3.10 / exp. 2-3",
        "Proximal u and v actuation give the same response about their own axes.",
        ("pcc/exp2_joints.png", "pcc/exp3_joints.png"),
        _exp2_3,
    ),
    Claim(
        "Fig. 3.11 / exp. 4",
        "With the same torque on both sections the proximal section bends less: it carries "
        "the distal mass.",
        ("pcc/exp4_joints.png", "pcc/exp4_backbone.png"),
        _exp4,
    ),
    Claim(
        "Fig. 3.12 / exp. 5", "Opposing torques give an S shape.", ("pcc/exp5_joints.png",), _exp5
    ),
    Claim(
        "Fig. 3.13 / exp. 6",
        "Orthogonal bending planes give a spatial shape.",
        ("pcc/exp6_backbone.png",),
        _exp6,
    ),
    Claim(
        "Fig. 3.14 / exp. 7",
        "Sinusoidal proximal torques move the proximal tip on a circle.",
        ("pcc/exp7_backbone.png",),
        _exp7,
    ),
    Claim(
        "Fig. 3.15",
        "More damping removes the oscillation of experiment 5.",
        ("pcc/exp5_damped_joints.png",),
        _fig_3_15,
    ),
    Claim(
        "Table 4.1 / Fig. 4.2",
        "The averaged planar policy steps into a goal view from its neighbours (> 75%), never "
        "crosses a boundary, and stays most where the goal is seen best.",
        ("search/fig_4_2_planar_policy.png", "search/planar_views.png"),
        _table_4_1,
    ),
    Claim(
        "Fig. 4.4",
        "Spatial search: theta_B strongly negative, theta_S above theta_I, both positive.",
        ("search/fig_4_4_spatial_theta.png",),
        _fig_4_4,
    ),
    Claim(
        "Fig. 4.5",
        "Larger alpha converges faster (with some instability at alpha = 1).",
        ("search/fig_4_5_alpha.png",),
        _rates("alpha"),
    ),
    Claim(
        "Fig. 4.6",
        "beta mostly affects theta_3: larger beta converges faster, less smoothly.",
        ("search/fig_4_6_beta.png",),
        _rates("beta"),
    ),
    Claim(
        "Fig. 4.9",
        "KMF 3 DoF completes the 17-goal line within 2 cm in under 180 s after the first goal.",
        ("kmf/3dof_line.png",),
        _kmf("3dof", "line", 180.0),
    ),
    Claim(
        "Fig. 4.10",
        "KMF 3 DoF follows the lemniscate.",
        ("kmf/3dof_lemniscate.png",),
        _kmf("3dof", "lemniscate"),
    ),
    Claim(
        "Fig. 4.11",
        "KMF 4 DoF follows the line, comparable to 3 DoF.",
        ("kmf/4dof_line.png",),
        _kmf("4dof", "line"),
    ),
    Claim(
        "Fig. 4.12",
        "KMF 4 DoF follows the lemniscate.",
        ("kmf/4dof_lemniscate.png",),
        _kmf("4dof", "lemniscate"),
    ),
    Claim(
        "Fig. 4.13",
        "KMF 6 DoF completes the line, 4-5 times slower.",
        ("kmf/6dof_line.png",),
        _kmf("6dof", "line"),
    ),
    Claim(
        "Delay stability",
        "(Beyond) The direct scheme's stability over delay x C_e, checked against the nonlinear "
        "diagram and the AutoDiffXd Jacobian of the whole diagram.",
        (
            "delay_stability/map_delay_Ce.png",
            "delay_stability/validation.png",
            "delay_stability/autodiff_check.png",
        ),
        _stability,
        True,
    ),
    Claim(
        "Wave channel",
        "(Beyond) Wave variables with a passivity controller keep the loop stable at 0.1, 0.5, 2 s "
        "and with jitter.",
        ("delay_stability/wave_energy.png",),
        _wave,
        True,
    ),
    Claim(
        "6 DoF lemniscate",
        "(Beyond) KMF 6 DoF completes the lemniscate, which the dissertation did not attempt.",
        ("kmf/6dof_lemniscate.png",),
        _kmf("6dof", "lemniscate"),
        True,
    ),
    Claim(
        "Leak fault",
        "(Beyond) With distal muscle 1 leaking, KMF 3 DoF still completes the line.",
        ("kmf/3dof_line_leak.png",),
        _kmf("3dof", "line", leak=True),
        True,
    ),
    Claim(
        "Rod theory",
        "(Beyond) Joints at the segments' midpoints converge to the exact elastica at second order "
        "(8 segments within 1% of L); the dissertation's base joints at first order.",
        ("rod_theory/statics.png", "rod_theory/dynamics.png"),
        _rod_theory,
        True,
    ),
    Claim(
        "Centring feature",
        "(Beyond) The goal-centring feature moves the search policy to the best view.",
        ("search/centring_occupancy.png",),
        _centring,
        True,
    ),
)


@dataclass(frozen=True)
class Row:
    """One evaluated claim. ``measured`` is the verdict the numbers give (True, False, None: see
    figure); ``run`` the source's run.json record (None: unknown provenance), ``run_text`` its
    description. Unpacks as ``(claim, text, holds, figures)``, holds being the verdict shown."""

    claim: Claim
    text: str
    measured: object
    figures: list
    run: object
    run_text: str

    @property
    def status(self) -> str:
        """ "not run", "unknown" (no valid run.json), "quick" or "full"."""
        if self.text.startswith("not run"):
            return "not run"
        return "unknown" if self.run is None else "quick" if self.run["quick"] else "full"

    @property
    def holds(self) -> Optional[bool]:
        """The verdict: ``measured`` for a full run, None (no verdict) otherwise."""
        return self.measured if self.status == "full" else None

    def __iter__(self):
        return iter((self.claim, self.text, self.holds, self.figures))


RUN_RECORD = "run.json"  # what continuum_drake.experiments.provenance.write_run_record writes


def read_run_record(out_dir: str) -> Optional[dict[str, Any]]:
    """The record in ``<out_dir>/run.json``, or None when it is missing, unreadable or has no
    boolean ``quick`` (provenance unknown). Never raises."""
    try:
        with open(os.path.join(out_dir, RUN_RECORD)) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("quick"), bool) else None


def describe_run(out: str, source: str) -> tuple[Optional[dict[str, Any]], str]:
    """(record or None, text): the provenance of ``<out>/<source>/`` as the report shows it."""
    if not os.path.isdir(os.path.join(out, source)):
        return None, "not run"
    record = read_run_record(os.path.join(out, source))
    if record is None:
        present = os.path.exists(os.path.join(out, source, RUN_RECORD))
        return None, f"provenance unknown ({RUN_RECORD} {'unreadable' if present else 'missing'})"
    kind = "quick run" if record["quick"] else "full run"
    return (
        record,
        f"{kind}, {record.get('date', 'date unknown')}, commit {record.get('commit', 'unknown')}",
    )


def _incomplete(claim, e):
    what = f"no {e.args[0]!r}" if isinstance(e, KeyError) and e.args else f"{type(e).__name__}: {e}"
    return f"not run (incomplete: {what} in {claim.source}/)"


def evaluate(out: str) -> list[Row]:
    """[Row] for every claim; text "not run (...)" when a file is missing or lacks what it needs."""
    runs, rows = {}, []
    for claim in CLAIMS:
        try:
            text, holds = claim.measure(out)
            text, holds = str(text), None if holds is None else bool(holds)
        except Missing as e:
            text, holds = f"not run ({e.args[0]} missing)", None
        except OSError as e:
            text, holds = f"not run ({claim.source}/ unreadable: {e})", None
        except INCOMPLETE as e:
            text, holds = _incomplete(claim, e), None
        if claim.source not in runs:
            runs[claim.source] = describe_run(out, claim.source)
        record, run_text = runs[claim.source]
        figures = [f for f in claim.figures if os.path.isfile(os.path.join(out, f))]
        rows.append(Row(claim, text, holds, figures, record, run_text))
    return rows


VERDICTS = {
    "not run": ("not run", "na"),
    "quick": ("quick run: no verdict", "na"),
    "unknown": ("unknown provenance: no verdict", "na"),
}
FULL_VERDICTS = {True: ("holds", "ok"), False: ("does not hold", "no"), None: ("see figure", "na")}


def verdict(row: Row) -> tuple[str, str]:
    """(label, css class) of a row's verdict cell."""
    return FULL_VERDICTS[row.holds] if row.status == "full" else VERDICTS[row.status]


def build_report(out: str = "out", report_dir: Optional[str] = None) -> str:
    """Write ``<out>/report/index.html`` with its images; return the page's path."""
    report_dir = os.path.join(out, "report") if report_dir is None else report_dir
    images = os.path.join(report_dir, "img")
    os.makedirs(images, exist_ok=True)
    rows = evaluate(out)
    body = []
    for title, beyond in (
        ("The dissertation's figures and tables", False),
        ("Beyond the dissertation", True),
    ):
        body.append(
            f"<h2>{title}</h2><table><tr><th>ref</th><th>claim</th><th>measured</th><th>verdict</th>"
            f"<th>run</th><th>figure</th></tr>"
        )
        for row in rows:
            if row.claim.beyond != beyond:
                continue
            cells = []
            for f in row.figures:
                name = f.replace("/", "__")
                shutil.copyfile(os.path.join(out, f), os.path.join(images, name))
                cells.append(
                    f'<a href="img/{name}"><img src="img/{name}" alt="{html.escape(f)}"></a>'
                )
            label, css = verdict(row)
            body.append(
                f"<tr><td>{html.escape(row.claim.ref)}</td><td>{html.escape(row.claim.claim)}</td>"
                f'<td>{html.escape(row.text)}</td><td class="{css}">{html.escape(label)}</td>'
                f"<td>{html.escape(row.run_text)}</td><td>{''.join(cells) or '-'}</td></tr>"
            )
        body.append("</table>")
    sources = {}
    for row in rows:
        sources.setdefault(row.claim.source, row)
    body.append(
        "<h2>Runs</h2><table><tr><th>out/ subdirectory</th><th>run</th><th>arguments</th></tr>"
    )
    for source, row in sources.items():
        argv = row.run.get("argv") if row.run is not None else None
        argv = " ".join(map(str, argv)) if isinstance(argv, list) else ""
        body.append(
            f"<tr><td>{html.escape(source)}/</td><td>{html.escape(row.run_text)}</td>"
            f"<td><code>{html.escape(argv) or '-'}</code></td></tr>"
        )
    body.append("</table>")
    statuses = [row.status for row in rows]
    counts = [
        sum(1 for row in rows if row.status == "full" and row.holds is v) for v in (True, False)
    ]
    unverified, missing = (
        statuses.count("quick") + statuses.count("unknown"),
        statuses.count("not run"),
    )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>continuum_drake reproduction report</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1400px; }}
table {{ border-collapse: collapse; width: 100%; margin-bottom: 2em; }}
td, th {{ border: 1px solid #bbb; padding: 6px; vertical-align: top; font-size: 14px; }}
img {{ max-width: 360px; display: block; margin-bottom: 4px; }}
.ok {{ background: #d8f5d0; }} .no {{ background: #f8d4d0; }} .na {{ background: #eee; }}
</style></head><body>
<h1>continuum_drake: reproduction of Frazelle (2021)</h1>
<p>{counts[0]} claims hold, {counts[1]} do not, {unverified} have no verdict (quick run or unknown provenance),
{missing} not run. Every number is read from the files the <code>diagrams/</code> scripts write under
<code>out/</code>; <code>make reproduce</code> runs them at full length. Only a full run gets a verdict: a
<code>--quick</code> run's numbers, or numbers without a <code>run.json</code> saying how they were made, are
shown but never counted as holding.</p>
{"".join(body)}
<script>
// For headless checks: record on the page how many images loaded.
window.addEventListener("load", () => {{
  const images = Array.from(document.images);
  const loaded = images.filter((i) => i.complete && i.naturalWidth > 0).length;
  document.body.setAttribute("data-images", `${{loaded}}/${{images.length}}`);
}});
</script>
</body></html>
"""  # noqa: E501 (the page's paragraph lines)
    path = os.path.join(report_dir, "index.html")
    write_text_atomic(path, page)
    return path


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(
        description="Write out/report/index.html from the scripts' results."
    )
    parser.add_argument("--out", default="out")
    args = parser.parse_args(argv)
    path = build_report(args.out)
    short = {"not run": "-", "quick": "quick", "unknown": "?"}
    for row in evaluate(args.out):
        mark = short.get(row.status) or (
            "-" if row.holds is None else "holds" if row.holds else "NO"
        )
        print(f"{row.claim.ref:<28} {mark:<6} {row.text}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
