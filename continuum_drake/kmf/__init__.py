"""Kinematic-Model-Free control (Ch. 4.2): ``controller`` holds the memory, the mappings, the
primitive integrator and ``KmfController``; ``loop`` holds ``KmfConfig`` and ``MakeKmfDiagram``
(KMF driving the OctArm's ``PccPlant`` through its regulators, seen by a camera)."""

from continuum_drake.kmf.controller import (
    MAPPINGS,
    IntegratorParams,
    KmfController,
    KmfController_,
    KmfMemory,
    KmfParams,
    KmfState,
    PrimitiveIntegrator,
    PrimitiveIntegrator_,
    mapping_matrix,
    saturate_pressures,
)
from continuum_drake.kmf.loop import (
    CAMERAS,
    REGULATOR_TIME_CONSTANT,
    KmfConfig,
    MakeKmfDiagram,
    kmf_model,
    primitive_scale,
    set_regulators_at_rest,
)

__all__ = [
    "CAMERAS",
    "MAPPINGS",
    "REGULATOR_TIME_CONSTANT",
    "IntegratorParams",
    "KmfConfig",
    "KmfController",
    "KmfController_",
    "KmfMemory",
    "KmfParams",
    "KmfState",
    "MakeKmfDiagram",
    "PrimitiveIntegrator",
    "PrimitiveIntegrator_",
    "kmf_model",
    "mapping_matrix",
    "primitive_scale",
    "saturate_pressures",
    "set_regulators_at_rest",
]
