"""Writes the chapter notebooks from the cell sources below (run after editing them).

python notebooks/make_notebooks.py
"""

import os

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = os.path.dirname(os.path.abspath(__file__))

CH3 = [
    new_markdown_cell("""# Chapter 3: piece-wise constant-curvature dynamics

The two-section OctArm of Table 3.1 as a `PccPlant` (2 segments per section, 8 DoF), hanging
(`gravity = (0, 0, 9.81)`: the straight backbone points along +z, the way a dropped mass falls).
This notebook checks the dissertation's two derivations against each other and against Drake,
runs one Table 3.2 experiment, and linearises the plant.

Set `CD_NOTEBOOK_DURATION` (seconds) for a shorter run; the tests do: the step then comes at a
quarter of the run instead of Table 3.2's 5 s, so a short run still shows the response.

Open it with Jupyter from the project's environment: `pip install -e '.[dev]'` (or `make test`,
which creates `.venv`), then `.venv/bin/jupyter lab notebooks/`. Meshcat cells print a URL that
stays live while the kernel runs."""),
    new_code_cell("""import os
import numpy as np
import matplotlib.pyplot as plt
from IPython.display import SVG, display

from continuum_drake.params import OCTARM_CH3
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.experiments.pcc_steps import (STEP_TIME, TABLE_3_2, build_experiment_diagram,
                                                   experiment_model, experiment_torques, simulate)
from continuum_drake.visualization import diagram_svg, MeshcatSegmentDrawer

DURATION = float(os.environ.get("CD_NOTEBOOK_DURATION", 20.0))
model = PccModel(OCTARM_CH3)
print(f"nq = {model.nq}, per-joint stiffness = {model.stiffness}")"""),
    new_markdown_cell("""## Euler-Lagrange (eq. 3.26) and Newton-Euler (Algorithm 1) agree

At a random state, M qdd + C qd + G + E + R from the closed form equals the recursive
Newton-Euler torque; M is symmetric positive definite and dM/dt - 2C is skew-symmetric
(eq. 3.20)."""),
    new_code_cell("""rng = np.random.default_rng(0)
q, qd, qdd = (rng.standard_normal(model.nq) * 0.5 for _ in range(3))
tau_el = (model.mass_matrix(q) @ qdd + model.coriolis_matrix(q, qd) @ qd + model.gravity_forces(q)
          + model.elastic_forces(q) + model.damping_forces(qd))
tau_ne = model.inverse_dynamics(q, qd, qdd)
N = (np.tensordot(qd, model.mass_matrix_derivatives(q), axes=(0, 0))
     - 2 * model.coriolis_matrix(q, qd))
print("max |tau_EL - tau_NE| =", np.abs(tau_el - tau_ne).max())
print("min eig M =", np.linalg.eigvalsh(model.mass_matrix(q)).min())
print("max |N + N^T| =", np.abs(N + N.T).max())"""),
    new_markdown_cell("## Experiment 4 of Table 3.2 as a Drake diagram"),
    new_code_cell("""experiment = TABLE_3_2[3]
exp_model = experiment_model(experiment)
step_time = min(STEP_TIME, DURATION / 4)
diagram, logger = build_experiment_diagram(exp_model,
                                           experiment_torques(exp_model, experiment, step_time))
display(SVG(diagram_svg(diagram.GetSubsystemByName("pcc_step_response"))))
t, x, stats = simulate(diagram, logger, DURATION)
print(f"{stats['real_time_factor']:.1f} x real time, {stats['steps']} steps")
fig, ax = plt.subplots(figsize=(8, 3.5))
for j in range(exp_model.num_segments):
    ax.plot(t, x[:, exp_model.v_index[j]], label=f"v{j + 1}")
ax.axvline(step_time, color="k", ls=":", lw=0.8, label="step")
ax.set_xlabel("time [s]"); ax.set_ylabel("joint angle [rad]"); ax.legend(); ax.grid(alpha=0.3)
q_end = x[-1, :exp_model.nq]
print("proximal bend", exp_model.section_bends(q_end)[0],
      "distal bend", exp_model.section_bends(q_end)[1])"""),
    new_markdown_cell("""## Linearisation at the hanging equilibrium

Drake's `Linearize` works on the plant alone (it converts it to AutoDiffXd). The heavy
damping of the light segments makes the plant stiff: eigenvalues reach about -3100 1/s while
the slow modes sit near -6 +- 8j 1/s, which is why the experiments integrate with an
L-stable implicit method (`radau3`)."""),
    new_code_cell("""from pydrake.systems.primitives import Linearize
from pydrake.systems.framework import OutputPortSelection
plant = PccPlant(model)
context = plant.CreateDefaultContext()
plant.GetInputPort("tau").FixValue(context, np.zeros(model.nq))
linear = Linearize(plant, context, input_port_index=plant.GetInputPort("tau").get_index(),
                   output_port_index=OutputPortSelection.kNoOutput)
eigenvalues = np.linalg.eigvals(linear.A())
print(np.sort_complex(eigenvalues))"""),
    new_markdown_cell("## Meshcat (open the printed URL while the kernel runs)"),
    new_code_cell("""from pydrake.geometry import Meshcat
meshcat = Meshcat()
print("live view:", meshcat.web_url())
MeshcatSegmentDrawer(meshcat, exp_model).draw(q_end)"""),
]

CH2 = [
    new_markdown_cell("""# Chapter 2: bilateral teleoperation of the OctArm with the HaptOct

The loop of Fig. 2.7 as one Drake diagram: the operator's hand drives the HaptOct; its cable
lengths become the OctArm's commanded configuration over a 26 Hz link with a one-way delay; the
slave's per-cable errors come back and the 2.5 kHz impedance display turns them into cable
forces. Here: experiment 3 of 2.2.9 (an unknown plane next to the slave), with the 0.1 s
Houston-Clemson delay of 2.4.

Set `CD_NOTEBOOK_DURATION` (seconds) for a shorter run; the tests do.

Open it with Jupyter from the project's environment: `pip install -e '.[dev]'` (or `make test`,
which creates `.venv`), then `.venv/bin/jupyter lab notebooks/`. Meshcat cells print a URL that
stays live while the kernel runs."""),
    new_code_cell("""import os
import numpy as np
import matplotlib.pyplot as plt
from IPython.display import SVG, display

from continuum_drake.experiments.teleoperation import (DISTAL, bending_direction,
                                                       experiment_config, run_config)
from continuum_drake.teleop import MakeTeleoperation
from continuum_drake.visualization import diagram_svg

duration = float(os.environ.get("CD_NOTEBOOK_DURATION", 35.0))
config = experiment_config("unknown_obstacle", one_way_delay=0.1, duration=duration)
display(SVG(diagram_svg(MakeTeleoperation(config))))"""),
    new_code_cell("""result = run_config(config)
print(f"{config.duration:g} s simulated at {result.real_time_factor:.1f} x real time")
for key, value in result.summary.items():
    print(f"  {key}: {value}")"""),
    new_markdown_cell("""## What the operator feels

Fig. 2.11b found the raw forces hard to read. Plotted against the master's bending direction,
they point at the obstacle (the plane blocks bending towards +x, phi = 0)."""),
    new_code_cell("""s = result.signals
q = s["master_configuration"][:, 3 * DISTAL: 3 * DISTAL + 2]
total = s["cable_forces"].sum(axis=1)
fig = plt.figure(figsize=(10, 3.8))
ax = fig.add_subplot(1, 2, 1)
ax.plot(result.times, q[:, 0], label="u"); ax.plot(result.times, q[:, 1], label="v")
ax.set_xlabel("time [s]"); ax.set_ylabel("master distal bend [rad]")
ax.legend(loc="upper left"); ax.grid(alpha=0.3)
force_axis = ax.twinx()
force_axis.fill_between(result.times, 0, total, color="tab:red", alpha=0.3)
force_axis.set_ylabel("total cable force [N]", color="tab:red")
polar = fig.add_subplot(1, 2, 2, projection="polar")
moving = np.hypot(q[:, 0], q[:, 1]) > 0.1
polar.scatter(bending_direction(q[moving, 0], q[moving, 1]), total[moving], s=3, c="tab:red")
polar.set_title("force [N] vs bending direction")"""),
    new_markdown_cell("## Meshcat (open the printed URL while the kernel runs)"),
    new_code_cell("""from pydrake.geometry import Meshcat
from continuum_drake.visualization import MeshcatSegmentDrawer
meshcat = Meshcat()
print("live view:", meshcat.web_url())
MeshcatSegmentDrawer(meshcat, result.model).draw(s["slave_state"][-1, :result.model.nq])"""),
]

CH2_DELAY = [
    new_markdown_cell("""# Chapter 2: delay and stability of the teleoperation loop

The dissertation left the effect of delay open (2.4, 5.1.1). `continuum_drake.analysis`
linearises the multi-rate loop of Fig. 2.7 (2.5 kHz haptic, 26 Hz link, 2 ms slave, 4 ms
controller) as one periodic linear system and measures stability by the spectral radius of its
monodromy (one 0.192 s hyperperiod). Set `CD_NOTEBOOK_QUICK=1` for coarse grids (the tests do).

Open it with Jupyter from the project's environment: `pip install -e '.[dev]'` (or `make test`,
which creates `.venv`), then `.venv/bin/jupyter lab notebooks/`. Meshcat cells print a URL that
stays live while the kernel runs."""),
    new_code_cell("""import os
import numpy as np
import matplotlib.pyplot as plt
from IPython.display import SVG, display
from continuum_drake.analysis import (analysis_config, critical_value, delay_stability_map,
                                      validate_point)
from continuum_drake.teleop import MakeTeleoperation
from continuum_drake.visualization import diagram_svg
quick = os.environ.get("CD_NOTEBOOK_QUICK") == "1"
display(SVG(diagram_svg(MakeTeleoperation(analysis_config(0.1)))))
gains = np.geomspace(100, 3000, 5 if quick else 10)
delays = np.linspace(0.0, 0.3, 4 if quick else 10)
rho, sigma = delay_stability_map(lambda d, g: analysis_config(d, C_e=g), delays, gains)
fig, ax = plt.subplots(figsize=(6, 4))
mesh = ax.pcolormesh(gains, delays, sigma, shading="auto", cmap="RdBu_r", vmin=-6, vmax=6)
ax.contour(gains, delays, rho, levels=[1.0], colors="k")
ax.set_xscale("log"); ax.set_xlabel("C_e [N/m]"); ax.set_ylabel("one-way delay [s]")
fig.colorbar(mesh, label="growth rate [1/s]")
fine = np.geomspace(100, 3000, 15 if quick else 40)
rho_fine = delay_stability_map(lambda d, g: analysis_config(d, C_e=g), [0.1], fine)[0][0]
print("largest C_e stable at 0.1 s one-way delay:", critical_value(fine, rho_fine), "N/m")"""),
    new_markdown_cell("## The linear prediction against the nonlinear diagram"),
    new_code_cell("""check = validate_point(analysis_config(0.1, C_e=300.0, duration=3.5),
                       np.tile([0.02, 0.02, 0.002], 3), 1.0, 3.0)
print({k: v for k, v in check.items() if not isinstance(v, np.ndarray)})
plt.figure(figsize=(6, 3))
plt.semilogy(check["times"], check["deviation_nonlinear"], label="nonlinear diagram")
plt.semilogy(check["times"], check["deviation_linear"], "--", label="linear model")
plt.xlabel("time [s]"); plt.legend()"""),
    new_markdown_cell("""## The assembled model against the AutoDiffXd Jacobian of the whole diagram

Every block of the loop is scalar-convertible, so the whole diagram converts with
`ToAutoDiffXd` and runs, multi-rate events and all, under `Simulator_[AutoDiffXd]`. Its Jacobian
over two hyperperiods (960 haptic ticks, the 0.2 s round trip included) against the product of
the assembled per-tick maps, block pair by block pair:"""),
    new_code_cell("""from continuum_drake.analysis import (diagram_jacobian, jacobian_mismatch,
                                      linear_jacobian, linearize_teleoperation)
config = analysis_config(0.1, C_e=467.0)
J, rows, columns = diagram_jacobian(config, 960)
mismatch = jacobian_mismatch(J, linear_jacobian(linearize_teleoperation(config), 960),
                             rows, columns)
print("largest relative mismatch:", max(mismatch.values()),
      "at", max(mismatch, key=mismatch.get))"""),
    new_markdown_cell(
        "## Meshcat: the slave at the analysis' operating point (open the printed URL)"
    ),
    new_code_cell("""from pydrake.geometry import Meshcat
from continuum_drake.pcc import PccModel
from continuum_drake.params import OCTARM
from continuum_drake.visualization import MeshcatSegmentDrawer
meshcat = Meshcat()
print("live view:", meshcat.web_url())
slave = PccModel(OCTARM, 2, extensible=True)
MeshcatSegmentDrawer(meshcat, slave).draw(slave.default_q())"""),
]

CH4_KMF = [
    new_markdown_cell("""# Chapter 4.2: Kinematic-Model-Free control of the OctArm

KMF learns, primitive by primitive, how the tip moves, and combines the nearest remembered
primitives (eq. 4.12-4.17) to step towards each goal. Here: the 3 DoF mapping on the line of
4.2.5 (`CD_NOTEBOOK_QUICK=1`: its first 4 goals only).

Open it with Jupyter from the project's environment: `pip install -e '.[dev]'` (or `make test`,
which creates `.venv`), then `.venv/bin/jupyter lab notebooks/`. Meshcat cells print a URL that
stays live while the kernel runs."""),
    new_code_cell("""import os
import numpy as np
import matplotlib.pyplot as plt
from IPython.display import SVG, display
from continuum_drake.experiments.kmf_tracking import line_path, run_kmf
from continuum_drake.kmf.loop import KmfConfig, MakeKmfDiagram
from continuum_drake.visualization import diagram_svg
goals = line_path()[:4] if os.environ.get("CD_NOTEBOOK_QUICK") == "1" else line_path()
display(SVG(diagram_svg(MakeKmfDiagram(KmfConfig(goals=goals.tolist())))))
run = run_kmf("3dof", goals=goals, duration=300.0)
print(run.summary)
seen = np.all(np.isfinite(run.tip), axis=1)
fig, ax = plt.subplots(figsize=(5, 4))
ax.plot(run.tip[seen, 0], run.tip[seen, 1], lw=0.8, label="tip")
for p in goals:
    ax.add_patch(plt.Circle((p[0], p[1]), 0.02, color="tab:green", alpha=0.2))
ax.plot(goals[:, 0], goals[:, 1], "k.", label="goals")
ax.invert_yaxis(); ax.set_aspect("equal"); ax.legend()
ax.set_xlabel("camera x [m]"); ax.set_ylabel("camera y [m]")"""),
    new_markdown_cell("## Meshcat: the OctArm and the goals (open the printed URL)"),
    new_code_cell("""from pydrake.geometry import Meshcat, Sphere, Rgba
from pydrake.math import RigidTransform
from continuum_drake.kmf.loop import kmf_model
from continuum_drake.perception import KMF_CAMERA
from continuum_drake.visualization import MeshcatSegmentDrawer
meshcat = Meshcat()
print("live view:", meshcat.web_url())
MeshcatSegmentDrawer(meshcat, kmf_model()).draw(kmf_model().default_q())
for k, goal in enumerate(goals):
    meshcat.SetObject(f"goals/{k}", Sphere(0.02), Rgba(0.1, 0.8, 0.1, 0.4))
    meshcat.SetTransform(f"goals/{k}", RigidTransform(KMF_CAMERA.multiply(goal)))"""),
]


CH4_SEARCH = [
    new_markdown_cell("""# Chapter 4.1: actor-critic search with the Tendril's endoscope camera

The Tendril (universal-joint chain of 2.3.1) in a dark, empty world with one bright goal. Each
discrete configuration is rendered once by an `RgbdSensor` on the tip; the features I_avg and
S_obj of the image drive a softmax policy learned by Algorithm 2. Set `CD_NOTEBOOK_QUICK=1`
for fewer runs (the tests do).

Open it with Jupyter from the project's environment: `pip install -e '.[dev]'` (or `make test`,
which creates `.venv`), then `.venv/bin/jupyter lab notebooks/`. Meshcat cells print a URL that
stays live while the kernel runs."""),
    new_code_cell("""import os
import numpy as np
import matplotlib.pyplot as plt
from IPython.display import SVG, display
from continuum_drake.experiments.search_studies import planar_study, spatial_study
from continuum_drake.search import SearchProblem
from continuum_drake.visualization import diagram_svg
quick = os.environ.get("CD_NOTEBOOK_QUICK") == "1"
problem = SearchProblem.planar()
display(SVG(diagram_svg(problem.scene.diagram)))
fig, axes = plt.subplots(3, 5, figsize=(12, 6))
for s, ax in enumerate(axes.flat):
    ax.imshow(problem.images[s]); ax.axis("off")
    ax.set_title(f"S{s + 1}: S_obj {problem.features(s)[1]:.2f}", fontsize=8)"""),
    new_markdown_cell("## The planar study (4.1.5): the averaged policy, in the form of Table 4.1"),
    new_code_cell("""result = planar_study(runs_per_state=2 if quick else 10, problem=problem)
print("actions:", problem.action_names)
print("percent, one column per state S1..S15:")
print(np.array2string(100 * result.policy.T, precision=1, suppress_small=True, max_line_width=200))
print("theta mean (dI_avg, dS_obj, B):", result.theta.mean(axis=0).round(2))"""),
    new_markdown_cell("## The spatial study (4.1.6): convergence of theta"),
    new_code_cell("""spatial = spatial_study(iterations=500 if quick else 2000)
h = spatial.theta_history
fig, ax = plt.subplots(figsize=(6, 3.5))
for f, name in enumerate(["dI_avg", "dS_obj", "B"]):
    m, sd = h[:, :, f].mean(0), h[:, :, f].std(0)
    ax.plot(m, label=name); ax.fill_between(np.arange(len(m)), m - sd, m + sd, alpha=0.25)
ax.set_xlabel("iteration"); ax.set_ylabel("theta [-]"); ax.legend()
print("final theta:", spatial.theta.mean(axis=0).round(2))"""),
    new_markdown_cell("## Live view: the learned policy's most likely path from S1"),
    new_code_cell("""from pydrake.geometry import StartMeshcat
from continuum_drake.tendril import TendrilScene
meshcat = StartMeshcat()
scene = TendrilScene(meshcat=meshcat)
print("live view:", meshcat.web_url())
s = 0
for _ in range(6):
    scene.publish(problem.joint_positions(s))
    s = int(problem.next_state[s, np.argmax(result.policy[s])])
print("ends in", problem.state_name(s))"""),
]


def main():
    for name, cells in {
        "ch2_teleoperation": CH2,
        "ch2_delay_stability": CH2_DELAY,
        "ch3_dynamics": CH3,
        "ch4_kmf": CH4_KMF,
        "ch4_search": CH4_SEARCH,
    }.items():
        nb = new_notebook(
            cells=cells,
            metadata={
                "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}
            },
        )
        nbformat.write(nb, os.path.join(HERE, f"{name}.ipynb"))
        print(f"wrote notebooks/{name}.ipynb")


if __name__ == "__main__":
    main()
