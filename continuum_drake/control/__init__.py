"""Controllers that use the PCC model (3.5, 5.2; docs/control.md): ``ReactionCancelling``."""

from continuum_drake.control.reaction_cancelling import ReactionCancelling, ReactionCancelling_

__all__ = ["ReactionCancelling", "ReactionCancelling_"]
