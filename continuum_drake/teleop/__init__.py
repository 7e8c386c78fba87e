"""Bilateral teleoperation of the OctArm by the HaptOct (Fig. 2.7).

``MakeTeleoperation(config)`` builds the loop as a Diagram with exported ports, from
``AddHaptOctMaster``, ``AddOctArmSlave`` and one ``Add...Channel`` (``builders``);
``TeleopConfig`` and the operator intents are in ``config``; ``simulate_teleoperation`` runs a
loop and logs every exported port (``simulate``). The experiments of 2.2.9 (``experiment_config``,
``run_teleoperation``) live in ``continuum_drake.experiments.teleoperation``.
"""

from continuum_drake.teleop.builders import (
    CHANNEL_BUILDERS,
    AddDirectChannel,
    AddHaptOctDevice,
    AddHaptOctMaster,
    AddModelMediatedChannel,
    AddOctArm,
    AddOctArmSlave,
    AddTeleoperation,
    AddWaveChannel,
    DirectChannel,
    HaptOctMaster,
    MakeTeleoperation,
    ModelMediatedChannel,
    OctArmSlave,
    Teleoperation,
    WaveChannel,
    rest_command,
    slave_model,
)
from continuum_drake.teleop.config import (
    CHANNELS,
    LOG_PERIOD,
    SLAVE_TIME_STEP,
    ExtensionIntent,
    HoldIntent,
    SweepIntent,
    TeleopConfig,
    master_hold,
)
from continuum_drake.teleop.simulate import LOGGED_PORTS, TeleopRun, simulate_teleoperation


__all__ = ["CHANNEL_BUILDERS", "CHANNELS", "LOG_PERIOD", "LOGGED_PORTS", "SLAVE_TIME_STEP", "AddDirectChannel",
           "AddHaptOctDevice", "AddHaptOctMaster", "AddModelMediatedChannel", "ModelMediatedChannel", "AddOctArm",
           "AddOctArmSlave", "AddTeleoperation", "AddWaveChannel", "DirectChannel",
           "ExtensionIntent", "HaptOctMaster", "HoldIntent", "MakeTeleoperation", "OctArmSlave", "SweepIntent",
           "Teleoperation", "TeleopConfig", "TeleopRun", "WaveChannel", "master_hold",
           "rest_command", "simulate_teleoperation", "slave_model"]
