"""Deprecated path: the Table 3.2 experiments moved to ``continuum_drake.experiments.pcc_steps``
(``StepTorques`` to ``continuum_drake.pcc``). Importing this module warns and re-exports them."""

import warnings

warnings.warn("continuum_drake.pcc_experiments moved to continuum_drake.experiments.pcc_steps",
              DeprecationWarning, stacklevel=2)

from continuum_drake.experiments.pcc_steps import *  # noqa: E402,F401,F403
from continuum_drake.experiments.pcc_steps import __all__  # noqa: E402,F401
