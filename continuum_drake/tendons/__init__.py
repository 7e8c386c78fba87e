"""Tendon actuation of PCC robots: routing through spacer disks (``routing``), the actuation
system (``actuation``) and the tendon-driven Tendril (``tendril``); docs/tendons.md."""

from continuum_drake.tendons.routing import CONTROL_MODES, TendonGeometry, TendonRouting

__all__ = ["CONTROL_MODES", "TendonGeometry", "TendonRouting"]
