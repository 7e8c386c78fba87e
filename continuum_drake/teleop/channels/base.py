"""What every channel configuration offers (``ChannelConfigBase``), with the defaults most
channels take; each channel's module adds its builders."""

from typing import TYPE_CHECKING, ClassVar

if TYPE_CHECKING:
    from continuum_drake.teleop.config import Intent, TeleopConfig


class ChannelConfigBase:
    """The interface of a channel's configuration (a dataclass that derives from this):

    * ``name``: the channel's name (``CHANNELS``); ``renders_locally``: True if the master
      renders the contact where the master is now (no round trip before it is felt);
      ``runs_distributed``: True if ``continuum_drake.distributed`` runs it across processes;
    * ``felt_force_offset()`` and ``operator_intent(intent, config)`` (defaults here: no
      offset, the intent unchanged);
    * ``add(builder, master, slave, config)``: the channel in one process, returning handles
      with ``ports`` (exported by ``MakeTeleoperation``) and ``slave_command``;
    * ``add_slave_half(builder, slave, config, command)`` and ``add_master_half(builder, master,
      config, error, model, fade)``: its parts of the two programs.
    """

    name: ClassVar[str]
    renders_locally: ClassVar[bool] = False
    runs_distributed: ClassVar[bool] = True

    def felt_force_offset(self) -> float:
        """The constant cable tension [N] the device displays beyond the felt force: none."""
        return 0.0

    def operator_intent(self, intent: "Intent", config: "TeleopConfig") -> "Intent":
        """What the operator's hand does on this channel: ``intent`` unchanged."""
        return intent


__all__ = ["ChannelConfigBase"]
