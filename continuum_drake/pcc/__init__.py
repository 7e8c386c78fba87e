"""The piece-wise constant-curvature robot: ``PccModel`` (the dissertation's algorithms,
``model``), the same chain as a Drake ``MultibodyPlant`` (SDF, internal plant, projection, joint
springs: ``multibody_chain``), ``PccPlant`` (the Drake system, ``plant``) and ``MakePccDiagram``
(a torque source driving a plant, ``diagram``)."""

from continuum_drake.params import HANGING
from continuum_drake.pcc.diagram import MakePccDiagram, StepTorques, default_simulator_config
from continuum_drake.pcc.model import JOINT_PLACEMENTS, PccModel, scaled_model
from continuum_drake.pcc.multibody_chain import (
    JointSprings,
    JointSprings_,
    chain_links,
    internal_plant,
    make_multibody_diagram,
    make_multibody_plant,
    multibody_projection,
    to_sdf,
)
from continuum_drake.pcc.plant import DYNAMICS, PccPlant, PccPlant_

__all__ = [
    "HANGING",
    "DYNAMICS",
    "JOINT_PLACEMENTS",
    "JointSprings",
    "JointSprings_",
    "MakePccDiagram",
    "PccModel",
    "PccPlant",
    "PccPlant_",
    "StepTorques",
    "chain_links",
    "default_simulator_config",
    "internal_plant",
    "make_multibody_diagram",
    "make_multibody_plant",
    "multibody_projection",
    "scaled_model",
    "to_sdf",
]
