"""Links between master and slave (the T_delay block of Fig. 2.7): ``NetworkLink`` (``link``) and
the wave-variable channel (``wave``)."""

from continuum_drake.network.link import DEFAULT_LINK_RATE, LinkParams, NetworkLink, NetworkLink_, packet_fate
from continuum_drake.network.wave import PassivityObserver, WaveMaster, WaveParams, WaveSlave, WaveVariableLink

__all__ = ["DEFAULT_LINK_RATE", "LinkParams", "NetworkLink", "NetworkLink_", "PassivityObserver", "WaveMaster",
           "WaveParams", "WaveSlave", "WaveVariableLink", "packet_fate"]
