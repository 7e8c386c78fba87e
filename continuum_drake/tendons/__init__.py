"""Tendon actuation of PCC robots: routing through spacer disks (``routing``), the actuation
system (``actuation``), the controller from bends to tendon commands (``controller``) and the
tendon-driven Tendril (``tendril``); docs/tendons.md."""

from continuum_drake.tendons.actuation import COMMAND_PORTS, TendonActuation, TendonActuation_
from continuum_drake.tendons.controller import (
    TendonController,
    TendonController_,
    TendonControllerParams,
    holding_tensions,
)
from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry, TendonRouting
from continuum_drake.tendons.tendril import (
    AddTendril,
    AddTendrilSlave,
    TendonDrive,
    TendrilConfig,
    TendrilRobot,
)
from continuum_drake.tendons.tension_inputs import TensionInputs

__all__ = [
    "AddTendril",
    "AddTendrilSlave",
    "COMMAND_PORTS",
    "CONTROL_MODES",
    "TendonActuation",
    "TendonActuation_",
    "TendonController",
    "TendonController_",
    "TendonControllerParams",
    "TendonGeometry",
    "TendonDrive",
    "TendonRouting",
    "TensionInputs",
    "TendrilConfig",
    "TendrilRobot",
    "holding_tensions",
]
