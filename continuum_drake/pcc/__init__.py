"""The piece-wise constant-curvature robot: ``PccModel`` (the dissertation's algorithms,
``model``), ``PccPlant`` (the Drake system, ``plant``) and ``MakePccDiagram`` (a torque source
driving a plant, ``diagram``)."""

from continuum_drake.params import HANGING
from continuum_drake.pcc.model import JOINT_PLACEMENTS, PccModel
from continuum_drake.pcc.plant import DYNAMICS, PccPlant, PccPlant_
from continuum_drake.pcc.diagram import MakePccDiagram, StepTorques, default_simulator_config

__all__ = ["HANGING", "DYNAMICS", "JOINT_PLACEMENTS", "MakePccDiagram", "PccModel", "PccPlant", "PccPlant_", "StepTorques",
           "default_simulator_config"]
