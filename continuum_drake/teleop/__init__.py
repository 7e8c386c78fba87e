"""Bilateral teleoperation of the OctArm by the HaptOct (Fig. 2.7).

``MakeTeleoperation(config)`` builds the loop as a Diagram with exported ports (``loop``), from
``AddHaptOctMaster`` (``haptoct_master``), ``AddOctArmSlave`` (``octarm_slave``; or, with
``slave: tendril``, ``AddTendrilTeleopSlave``, ``tendril_slave``) and the channel
``config.channel`` builds (``channels``: direct, wave, model-mediated); ``TeleopConfig`` and the
operator intents are in ``config``; ``simulate_teleoperation`` runs a loop and logs every
exported port (``simulate``). The experiments of 2.2.9 (``experiment_config``,
``run_teleoperation``) live in ``continuum_drake.experiments.teleoperation``.
"""

from continuum_drake.teleop.channels import (
    CHANNEL_CONFIGS,
    CHANNELS,
    AddDirectChannel,
    AddEnvironmentEstimation,
    AddModelMediatedChannel,
    AddModelRendering,
    AddWaveChannel,
    ChannelConfig,
    DirectChannel,
    DirectChannelConfig,
    EnvironmentEstimation,
    ModelMediatedChannel,
    ModelMediatedChannelConfig,
    ModelRendering,
    WaveChannel,
    WaveChannelConfig,
    channel_config,
)
from continuum_drake.teleop.config import (
    LOG_PERIOD,
    SLAVE_TIME_STEP,
    ExtensionIntent,
    HoldIntent,
    SweepIntent,
    TeleopConfig,
    master_hold,
)
from continuum_drake.teleop.haptoct_master import AddHaptOctDevice, AddHaptOctMaster, HaptOctMaster
from continuum_drake.teleop.loop import (
    MASTER_PORTS,
    SLAVE_PORTS,
    AddTeleoperation,
    MakeTeleoperation,
    Teleoperation,
)
from continuum_drake.teleop.octarm_slave import (
    AddOctArm,
    AddOctArmSlave,
    OctArmSlave,
    rest_command,
    slave_model,
)
from continuum_drake.teleop.simulate import LOGGED_PORTS, TeleopRun, simulate_teleoperation
from continuum_drake.teleop.tendril_slave import (
    AddTendrilTeleopSlave,
    TendrilCommandInterface,
    TendrilTeleopSlave,
)

__all__ = [
    "CHANNELS",
    "CHANNEL_CONFIGS",
    "LOG_PERIOD",
    "LOGGED_PORTS",
    "MASTER_PORTS",
    "SLAVE_PORTS",
    "SLAVE_TIME_STEP",
    "AddDirectChannel",
    "AddEnvironmentEstimation",
    "AddHaptOctDevice",
    "AddHaptOctMaster",
    "AddModelMediatedChannel",
    "AddModelRendering",
    "AddOctArm",
    "AddOctArmSlave",
    "AddTeleoperation",
    "AddTendrilTeleopSlave",
    "AddWaveChannel",
    "ChannelConfig",
    "DirectChannel",
    "DirectChannelConfig",
    "EnvironmentEstimation",
    "ExtensionIntent",
    "HaptOctMaster",
    "HoldIntent",
    "MakeTeleoperation",
    "ModelMediatedChannel",
    "ModelMediatedChannelConfig",
    "ModelRendering",
    "OctArmSlave",
    "SweepIntent",
    "Teleoperation",
    "TeleopConfig",
    "TeleopRun",
    "TendrilCommandInterface",
    "TendrilTeleopSlave",
    "WaveChannel",
    "WaveChannelConfig",
    "channel_config",
    "master_hold",
    "rest_command",
    "simulate_teleoperation",
    "slave_model",
]
