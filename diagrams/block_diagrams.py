"""Regenerate the block diagrams committed in diagrams/ (the README and docs show them).

    python diagrams/block_diagrams.py [--check]

teleoperation.svg (``MakeTeleoperation`` of experiment 3 at 0.1 s), pcc_step_response.svg
(``MakePccDiagram`` of Table 3.2's experiment 4) and search_scene.svg (the Tendril scene). The
scripts write their own copies under out/; tests/diagrams/test_block_diagrams.py checks that these
committed copies show every system and exported port of today's diagrams. ``--check`` writes
nothing and exits 1 when a committed copy is out of date.
"""

import argparse
import os
import sys

from continuum_drake.experiments.pcc_steps import TABLE_3_2, experiment_model, experiment_torques
from continuum_drake.experiments.teleoperation import experiment_config
from continuum_drake.pcc import MakePccDiagram
from continuum_drake.teleop import MakeTeleoperation
from continuum_drake.tendril import TendrilScene
from continuum_drake.visualization import save_diagram_svg

HERE = os.path.dirname(os.path.abspath(__file__))


def committed_diagrams():
    """{file name in diagrams/: the Diagram it draws}."""
    model = experiment_model(TABLE_3_2[3])
    return {
        "teleoperation.svg": MakeTeleoperation(experiment_config("unknown_obstacle", 0.1)),
        "pcc_step_response.svg": MakePccDiagram(model, experiment_torques(model, TABLE_3_2[3])),
        "search_scene.svg": TendrilScene().diagram,
    }


def missing_labels(diagram, svg_text):
    """Names of the diagram's subsystems and exported ports that the SVG text does not show."""
    systems = [system.get_name() for system in diagram.GetSystems()]
    ports = [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]
    ports += [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())]
    return [name for name in systems if f"name={name}<" not in svg_text] + [
        name for name in ports if f">{name}<" not in svg_text
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check the committed copies")
    args = parser.parse_args(argv)
    stale = []
    for name, diagram in committed_diagrams().items():
        path = os.path.join(HERE, name)
        if args.check:
            text = open(path).read() if os.path.exists(path) else ""
            if missing_labels(diagram, text):
                stale.append(name)
        else:
            save_diagram_svg(diagram, path)
            print(f"wrote {path}")
    if stale:
        print(
            f"out of date: {', '.join(stale)} (run python diagrams/block_diagrams.py)",
            file=sys.stderr,
        )
        raise SystemExit(1)


if __name__ == "__main__":
    main()
