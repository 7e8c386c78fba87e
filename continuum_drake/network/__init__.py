"""Links between master and slave (the T_delay block of Fig. 2.7): ``NetworkLink`` (``link``), the
wave-variable channel (``wave``) and model-mediated teleoperation (``model_mediated``)."""

from continuum_drake.network.link import (
    DEFAULT_LINK_RATE,
    LinkParams,
    NetworkLink,
    NetworkLink_,
    packet_fate,
)
from continuum_drake.network.model_mediated import (
    MODEL_FIELDS,
    EnvironmentEstimator,
    EstimatorParams,
    ModelRenderer,
    RendererParams,
)
from continuum_drake.network.wave import (
    PassivityObserver,
    WaveMaster,
    WaveParams,
    WaveSlave,
    WaveVariableLink,
)

__all__ = [
    "MODEL_FIELDS",
    "EnvironmentEstimator",
    "EstimatorParams",
    "ModelRenderer",
    "RendererParams",
    "DEFAULT_LINK_RATE",
    "LinkParams",
    "NetworkLink",
    "NetworkLink_",
    "PassivityObserver",
    "WaveMaster",
    "WaveParams",
    "WaveSlave",
    "WaveVariableLink",
    "packet_fate",
]
