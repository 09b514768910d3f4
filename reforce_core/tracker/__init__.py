"""The ReForce force tracker: training samples, standardisation, model, training, runtime.

Torch-free imports here (the runtime path): ``ReForceTracker``,
``InvalidInput``, the configs. Training lives in
``reforce_core.tracker.train`` and the torch model in ``reforce_core.tracker.model``.
"""
from reforce_core.tracker.config import (
                                         DEFAULT_INPUT_VARIANT,
                                         INPUT_VARIANTS,
                                         NormalizationConfig,
                                         PolicyConfig,
                                         SampleConfig,
                                         TrackerConfigError,
                                         TrainConfig,
)
from reforce_core.tracker.runtime import InvalidInput, ReForceTracker

__all__ = ["DEFAULT_INPUT_VARIANT", "INPUT_VARIANTS", "NormalizationConfig", "PolicyConfig", "SampleConfig",
           "TrackerConfigError", "TrainConfig", "InvalidInput", "ReForceTracker"]
