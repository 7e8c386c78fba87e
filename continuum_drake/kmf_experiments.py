"""Deprecated path: KMF tracking moved to ``continuum_drake.experiments.kmf_tracking`` and its
loop to ``continuum_drake.kmf_loop`` (``MakeKmfDiagram``). Importing this module warns and
re-exports them."""

import warnings

warnings.warn("continuum_drake.kmf_experiments moved to continuum_drake.experiments.kmf_tracking "
              "(the loop to continuum_drake.kmf_loop)", DeprecationWarning, stacklevel=2)

from continuum_drake.experiments.kmf_tracking import *  # noqa: E402,F401,F403
from continuum_drake.kmf_loop import REGULATOR_TIME_CONSTANT, KmfConfig, MakeKmfDiagram, primitive_scale  # noqa: E402,F401
