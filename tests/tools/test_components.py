"""docs/components.md's component table is the one the diagrams produce."""

import os

from continuum_drake.tools.components import component_table, markdown

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_every_project_component_is_listed_with_its_ports():
    rows, drake_used = component_table()
    names = {row[0] for row in rows}
    assert {
        "PccPlant",
        "HaptOctImpedance",
        "NetworkLink",
        "SlaveController",
        "KmfController",
        "WaveMaster",
        "MinimumEnergyEstimator",
        "JointSprings",
        "MarkerTracker",
        "EnvironmentEstimator",
        "ModelRenderer",
        "ReactionCancelling",
        "AdaptiveFeedforward",
        "PredictiveController",
        "TendonStateEstimator",
        "BodyContact",
    } <= names
    plant = next(row for row in rows if row[0] == "PccPlant")
    assert "`tau`[15]" in plant[3] and "`state`[30]" in plant[4]
    assert "MultibodyPlant" in drake_used and "RgbdSensor" in drake_used


def test_docs_table_is_current():
    readme = open(os.path.join(ROOT, "docs", "components.md")).read()
    block = readme.split("<!-- components:begin -->\n")[1].split("<!-- components:end -->")[0]
    assert block == markdown(), "regenerate with: python -m continuum_drake.tools.components"
