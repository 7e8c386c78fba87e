"""A person in the loop through a browser, on Drake's Meshcat: ``SliderIntent`` (the operator's
hand follows sliders for each master section's bend and extension) and ``MeshcatTeleopView``
(master and slave side by side, live, with the felt cable forces drawn on the master).

Use ``SliderIntent`` as a ``TeleopConfig.intent`` (the in-process loop, ``diagrams/
browser_operator.py``) or in ``continuum-drake master --operator browser``; open
``meshcat.web_url()`` in a browser and move the sliders under "Open Controls".
"""

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from continuum_drake.kinematics import section_transforms
from continuum_drake.params import HAPTOCT, OCTARM
from continuum_drake.teleop.config import master_hold
from continuum_drake.validation import require_positive
from continuum_drake.visualization import MeshcatRobotDrawer

AXES = ("u", "v", "s")


def slider_name(section: int, axis: str) -> str:
    """The Meshcat slider of ``axis`` ("u", "v": bend [rad]; "s": length [m]) of master
    ``section``."""
    unit = "m" if axis == "s" else "rad"
    what = "length" if axis == "s" else f"bend {axis}"
    return f"master section {section} {what} [{unit}]"


class SliderIntent:
    """The operator's intent (t -> (q, qd), 3N each) read from Meshcat sliders: one per master
    section for u and v ([-``max_bend``, ``max_bend``] rad) and s ([rest_length, max_length]
    m), starting at ``initial`` (default ``master_hold()``). The sliders are read at most every
    ``refresh`` [s] of simulated time (a Meshcat call costs more than a 2.5 kHz tick allows)."""

    def __init__(self, meshcat, params=HAPTOCT, initial=None, refresh=0.02, max_bend=1.2):
        require_positive("refresh", refresh)
        require_positive("max_bend", max_bend)
        self.meshcat, self.params, self.refresh = meshcat, params, refresh
        q0 = master_hold() if initial is None else np.asarray(initial, dtype=float)
        self.names = []
        for i in range(params.num_sections):
            for k, axis in enumerate(AXES):
                name = slider_name(i, axis)
                low, high = (
                    (params.rest_length, params.max_length)
                    if axis == "s"
                    else (-max_bend, max_bend)
                )
                meshcat.AddSlider(name, low, high, 0.001, float(np.clip(q0[3 * i + k], low, high)))
                self.names.append(name)
        self._q = np.array([meshcat.GetSliderValue(name) for name in self.names])
        self._zero = np.zeros_like(self._q)
        self._read_at = -np.inf

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if not t - self._read_at < self.refresh:
            self._q = np.array([self.meshcat.GetSliderValue(name) for name in self.names])
            self._read_at = t
        return self._q, self._zero

    def values(self) -> np.ndarray:
        """The sliders' present values (3N)."""
        return np.array([self.meshcat.GetSliderValue(name) for name in self.names])

    def remove(self) -> None:
        """Delete the sliders from the page."""
        for name in self.names:
            self.meshcat.DeleteSlider(name)


class MeshcatTeleopView(LeafSystem):
    """Master and slave side by side in Meshcat, redrawn at ``rate`` [Hz] (wall-clock paced runs).

    .. pydrake_system::

        name: MeshcatTeleopView
        input_ports:
        - master_configuration
        - slave_configuration
        - cable_forces

    ``master_configuration`` (3N: u, v [rad], s [m]) drawn under "master" at ``master_offset``
    [m]; ``slave_configuration`` (3N section coordinates U, V, s, e.g. ``slave_section_bends``
    or what the slave sent back) drawn under "slave"; ``cable_forces`` (3N [N]) drawn on the
    master as a red line per cable from its section's tip, ``force_scale`` [m/N] long, pulling
    towards the base.
    """

    def __init__(
        self,
        meshcat,
        rate=15.0,
        master_offset=(-0.45, 0.0, 0.0),
        slave_offset=(0.25, 0.0, 0.0),
        force_scale=0.01,
        master=HAPTOCT,
        slave=OCTARM,
    ):
        LeafSystem.__init__(self)
        require_positive("rate", rate)
        from pydrake.geometry import Rgba

        self.meshcat, self.force_scale = meshcat, force_scale
        N = master.num_sections
        self.N, self.d = N, master.cable_offset
        # Few balls per section: every pose is a websocket message, and a slow browser that falls
        # behind is disconnected by the server.
        self._master = MeshcatRobotDrawer(
            meshcat, [0.008] * N, points_per_section=6, prefix="master"
        )
        self._slave = MeshcatRobotDrawer(
            meshcat, [0.02] * len(slave), points_per_section=6, prefix="slave"
        )
        self._lines = [None] * (3 * N)
        # Looking along +y: bends in v (towards +x) are seen side on.
        meshcat.SetCameraPose(np.array([-0.1, -1.4, 0.45]), np.array([-0.1, 0.0, 0.25]))
        meshcat.SetTransform("master", RigidTransform(np.asarray(master_offset, dtype=float)))
        meshcat.SetTransform("slave", RigidTransform(np.asarray(slave_offset, dtype=float)))
        self._red = Rgba(0.9, 0.1, 0.1, 1.0)
        self._q_m = self.DeclareVectorInputPort("master_configuration", 3 * N)
        self._q_s = self.DeclareVectorInputPort("slave_configuration", 3 * len(slave))
        self._forces = self.DeclareVectorInputPort("cable_forces", 3 * N)
        self.DeclarePeriodicPublishEvent(1.0 / rate, 0.0, self._draw)

    def _draw(self, context):
        q_m = np.asarray(self._q_m.Eval(context)).reshape(-1, 3)
        self._master.draw(q_m)
        self._slave.draw(np.asarray(self._q_s.Eval(context)).reshape(-1, 3))
        forces = np.maximum(self._forces.Eval(context), 0.0)
        tips = section_transforms(q_m)
        for i in range(self.N):
            R, p = tips[i][:3, :3], tips[i][:3, 3]
            for c in range(3):
                k = 3 * i + c
                angle = 2.0 * np.pi * c / 3.0
                start = p + R @ np.array([self.d * np.cos(angle), self.d * np.sin(angle), 0.0])
                end = start - R[:, 2] * max(self.force_scale * forces[k], 1e-4)
                line = np.round(np.concatenate([start, end]), 4)  # redraw only what moved by 0.1 mm
                if not np.array_equal(line, self._lines[k]):
                    self.meshcat.SetLine(
                        f"master/forces/cable{k}", np.column_stack([start, end]), 3.0, self._red
                    )
                    self._lines[k] = line
