"""Configuration of the ACT reference policy and of its training (validated on construction).

Defaults are the paper's appendix table: history H = 9, chunk C = 32,
context MLP widths [128, 128, 256], 2-layer motion and force Transformer
decoders of width 256, 4 heads, feed-forward 1024, dropout 0.1, lambda_F = 1,
training anchors at 10 Hz.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

PHASE_DIM = 3   # phi = [tau, sin 2 pi tau, cos 2 pi tau]
DEVICES = ("cpu", "cuda")


def _positive_int(name: str, value) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ValueError(f"ACT config field '{name}' must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class ACTConfig:
    """The policy's shape. history_frames H and chunk_length C in control steps;
    history_stride: control steps between history frames; force_log_scale_n (N):
    forces enter as log(1 + max(F, 0) / scale) before z-scoring."""

    history_frames: int = 9
    history_stride: int = 1
    chunk_length: int = 32
    context_widths: tuple[int, ...] = (128, 128, 256)
    model_width: int = 256
    decoder_layers: int = 2
    attention_heads: int = 4
    feedforward_width: int = 1024
    dropout: float = 0.1
    force_log_scale_n: float = 0.1
    std_floor: float = 1e-3

    def __post_init__(self):
        for name in ("history_frames", "history_stride", "chunk_length", "model_width", "decoder_layers",
                     "attention_heads", "feedforward_width"):
            _positive_int(name, getattr(self, name))
        if not self.context_widths:
            raise ValueError("ACT config field 'context_widths' must list at least one width")
        for width in self.context_widths:
            _positive_int("context_widths", width)
        if self.model_width % self.attention_heads:
            raise ValueError(f"ACT config: model_width ({self.model_width}) must be a multiple of "
                             f"attention_heads ({self.attention_heads})")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"ACT config field 'dropout' must be in [0, 1), got {self.dropout}")
        for name in ("force_log_scale_n", "std_floor"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ACT config field '{name}' must be positive, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        data = asdict(self)
        data["context_widths"] = list(self.context_widths)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "ACTConfig":
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown ACT config field(s): {', '.join(sorted(unknown))}")
        kwargs = dict(data)
        if "context_widths" in kwargs:
            kwargs["context_widths"] = tuple(kwargs["context_widths"])
        return cls(**kwargs)


@dataclass(frozen=True)
class ACTTrainConfig:
    """Training: anchor_rate_hz (Hz) at which anchors are drawn from control-rate demonstrations
    (each epoch at a fresh random offset); lambda_force weighs L_F; lr, weight_decay of AdamW."""

    policy: ACTConfig = field(default_factory=ACTConfig)
    anchor_rate_hz: float = 10.0
    lambda_force: float = 1.0
    epochs: int = 300
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self):
        if not self.anchor_rate_hz > 0:
            raise ValueError(f"ACT training field 'anchor_rate_hz' must be positive, got {self.anchor_rate_hz}")
        if self.lambda_force < 0:
            raise ValueError(f"ACT training field 'lambda_force' must be non-negative, got {self.lambda_force}")
        _positive_int("epochs", self.epochs)
        _positive_int("batch_size", self.batch_size)
        for name in ("lr", "grad_clip"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ACT training field '{name}' must be positive, got {getattr(self, name)}")
        if self.weight_decay < 0:
            raise ValueError("ACT training field 'weight_decay' must be non-negative")
        if self.device not in DEVICES:
            raise ValueError(f"ACT training field 'device' must be one of {', '.join(DEVICES)}, got {self.device!r}")

    def to_dict(self) -> dict:
        data = asdict(self)
        data["policy"] = self.policy.to_dict()
        return data
