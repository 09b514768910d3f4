"""The hand: facts transcribed from hardware-facts.md, model authoring, HandSpec."""
from reforce_core.hand.spec import HandSpec, HandSpecMismatch, load_hand_spec

__all__ = ["HandSpec", "HandSpecMismatch", "load_hand_spec"]
