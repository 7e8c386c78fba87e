"""Teleoperation across a real network: the master and the slave as separate real-time programs over
LCM (``pydrake.lcm.DrakeLcm``). ``protocol``: message layouts, authentication and checks;
``systems``: the encoder, receiver, pacer and tick monitor; ``builders``: ``AddMasterLcmChannel``
and ``AddSlaveLcmChannel``. The programs themselves are ``continuum-drake master`` and
``continuum-drake slave`` (see ``docs/distributed.md``)."""

from continuum_drake.distributed.builders import (
    DEFAULT_POLL_RATE,
    AddMasterLcmChannel,
    AddSlaveLcmChannel,
    MasterLcmChannel,
    SlaveLcmChannel,
)
from continuum_drake.distributed.protocol import (
    COMMAND,
    FEEDBACK,
    KEY_FILE_VARIABLE,
    KEY_VARIABLE,
    PROTOCOL_VERSION,
    REJECTION_REASONS,
    ClockOffsetEstimator,
    MessageSpec,
    MessageVerifier,
    load_key,
    make_message,
)
from continuum_drake.distributed.systems import (
    FeedbackWatchdog,
    MessageEncoder,
    MessageReceiver,
    SpinPacer,
    TickMonitor,
    wall_clock,
)

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
"""LCM's default multicast group and port, with ttl=0: messages never leave this machine."""

__all__ = [
    "COMMAND",
    "DEFAULT_LCM_URL",
    "DEFAULT_POLL_RATE",
    "FEEDBACK",
    "KEY_FILE_VARIABLE",
    "KEY_VARIABLE",
    "PROTOCOL_VERSION",
    "REJECTION_REASONS",
    "AddMasterLcmChannel",
    "AddSlaveLcmChannel",
    "ClockOffsetEstimator",
    "FeedbackWatchdog",
    "MasterLcmChannel",
    "MessageEncoder",
    "MessageReceiver",
    "MessageSpec",
    "MessageVerifier",
    "SlaveLcmChannel",
    "SpinPacer",
    "TickMonitor",
    "load_key",
    "make_message",
    "wall_clock",
]
