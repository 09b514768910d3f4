"""Small synthetic demonstrations and a tiny ACT config for fast tests."""
from __future__ import annotations

import numpy as np

from reforce_core.act.config import ACTConfig, ACTTrainConfig
from reforce_core.act.dataset import Demonstration

TINY = ACTConfig(history_frames=3, chunk_length=8, context_widths=(32, 32), model_width=32, decoder_layers=1,
                 attention_heads=2, feedforward_width=64, dropout=0.0)


def synthetic_demos(spec, count: int = 3, steps: int = 60, rate_hz: float = 100.0) -> list[Demonstration]:
    """``count`` smooth close-squeeze-open demonstrations, each a little different."""
    demos = []
    for i in range(count):
        tau = np.linspace(0.0, 1.0, steps)
        closure = np.sin(np.pi * tau) ** 2 * (0.8 + 0.1 * i)
        q = spec.lower + (spec.upper - spec.lower) * (0.2 + 0.5 * closure[:, None])
        force = np.outer(np.clip(closure - 0.3, 0.0, None) * (1.0 + 0.2 * i), np.linspace(0.5, 1.5, spec.n_fingers))
        timeline = {"squeeze_end": 0.3 * (steps - 1) / rate_hz, "hold_end": 0.7 * (steps - 1) / rate_hz}
        demos.append(Demonstration(spec.clip(q), force, rate_hz, i, timeline))
    return demos


def tiny_train_config(epochs: int = 5, **overrides) -> ACTTrainConfig:
    return ACTTrainConfig(policy=overrides.pop("policy", TINY), epochs=epochs, batch_size=16, lr=3e-3,
                          anchor_rate_hz=overrides.pop("anchor_rate_hz", 50.0), **overrides)
