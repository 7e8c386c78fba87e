"""The channels between master and slave, one module each: a configuration dataclass (a member of
the ``ChannelConfig`` union, tagged in YAML: ``channel: !WaveChannelConfig {pretension: 3.0}``),
an ``Add...Channel`` builder and its handles, which know the channel's exported ``ports`` and the
``slave_command`` it delivers. A configuration builds its channel in one process (``add``) and its
two halves across the network (``add_slave_half``, ``add_master_half``), so that no builder
branches on the channel. A new channel is a new module here, named in ``ChannelConfig``.
"""

from typing import Union, get_args

from continuum_drake.teleop.channels.direct import (
    AddDirectChannel,
    DirectChannel,
    DirectChannelConfig,
)
from continuum_drake.teleop.channels.model_mediated import (
    AddEnvironmentEstimation,
    AddModelMediatedChannel,
    AddModelRendering,
    EnvironmentEstimation,
    ModelMediatedChannel,
    ModelMediatedChannelConfig,
    ModelRendering,
)
from continuum_drake.teleop.channels.wave import AddWaveChannel, WaveChannel, WaveChannelConfig

ChannelConfig = Union[DirectChannelConfig, WaveChannelConfig, ModelMediatedChannelConfig]
"""The channels a configuration can name; the first is the default (untagged in YAML)."""

CHANNEL_CONFIGS = {cls.name: cls for cls in get_args(ChannelConfig)}
"""Channel name ("direct", "wave", "model_mediated") -> its configuration class."""

CHANNELS = tuple(CHANNEL_CONFIGS)
"""The channels' names, for command lines and tables."""


def channel_config(channel: "str | ChannelConfig") -> ChannelConfig:
    """``channel`` itself if it is a channel configuration, else the default configuration of the
    channel of that name (one of ``CHANNELS``)."""
    if isinstance(channel, get_args(ChannelConfig)):
        return channel
    if not isinstance(channel, str) or channel not in CHANNEL_CONFIGS:
        raise ValueError(
            f"channel must be one of {CHANNELS} or a channel configuration "
            f"({', '.join(cls.__name__ for cls in get_args(ChannelConfig))}), got {channel!r:.100}"
        )
    return CHANNEL_CONFIGS[channel]()


__all__ = [
    "CHANNELS",
    "CHANNEL_CONFIGS",
    "AddDirectChannel",
    "AddEnvironmentEstimation",
    "AddModelMediatedChannel",
    "AddModelRendering",
    "AddWaveChannel",
    "ChannelConfig",
    "DirectChannel",
    "DirectChannelConfig",
    "EnvironmentEstimation",
    "ModelMediatedChannel",
    "ModelMediatedChannelConfig",
    "ModelRendering",
    "WaveChannel",
    "WaveChannelConfig",
    "channel_config",
]
