"""The ACT reference policy network and its masked chunk loss.

Inputs (standardised): the configuration history Q_t [B, H, J] and the phase
phi_t [B, 3]. Outputs (standardised): chunks q [B, C, J] and F [B, C, F_n]
for steps t … t+C−1.

Two branches that share nothing:

- motion: context MLP over (flattened Q_t, phi_t) -> a context vector; a
  Transformer decoder whose C learned query embeddings (plus the context)
  attend to the context token; a linear head to J joints.
- force: the same structure over phi_t alone; a head to F_n fingertips. It
  cannot see the history, and the model never sees the measured force.

No latent variable: the policy is deterministic.
"""
from __future__ import annotations

import torch
from torch import nn

from reforce_core.act.config import PHASE_DIM, ACTConfig


def context_mlp(in_dim: int, widths: tuple[int, ...], out_dim: int) -> nn.Sequential:
    """Linear+ReLU through ``widths``, then a projection to ``out_dim`` when the last width differs."""
    layers: list[nn.Module] = []
    previous = in_dim
    for i, width in enumerate(widths):
        layers.append(nn.Linear(previous, width))
        if i < len(widths) - 1:
            layers.append(nn.ReLU())
        previous = width
    if previous != out_dim:
        layers += [nn.ReLU(), nn.Linear(previous, out_dim)]
    return nn.Sequential(*layers)


class ChunkDecoder(nn.Module):
    """Context vector [B, D_in] -> chunk [B, C, out_dim] through a Transformer decoder."""

    def __init__(self, in_dim: int, out_dim: int, config: ACTConfig):
        super().__init__()
        width = config.model_width
        self.context = context_mlp(in_dim, config.context_widths, width)
        self.queries = nn.Parameter(torch.randn(config.chunk_length, width) * 0.02)
        layer = nn.TransformerDecoderLayer(d_model=width, nhead=config.attention_heads,
                                           dim_feedforward=config.feedforward_width, dropout=config.dropout,
                                           batch_first=True)
        self.decoder = nn.TransformerDecoder(layer, num_layers=config.decoder_layers)
        self.head = nn.Linear(width, out_dim)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        context = self.context(inputs)                          # [B, W]
        memory = context[:, None, :]                            # one context token
        target = self.queries[None, :, :] + context[:, None, :]  # [B, C, W]
        return self.head(self.decoder(target, memory))


class ACTPolicy(nn.Module):
    """The motion and force branches. forward(history [B,H,J], phase [B,3]) -> (q [B,C,J], F [B,C,F_n])."""

    def __init__(self, n_joints: int, n_fingers: int, config: ACTConfig):
        super().__init__()
        self.config = config
        self.n_joints = n_joints
        self.n_fingers = n_fingers
        self.motion = ChunkDecoder(config.history_frames * n_joints + PHASE_DIM, n_joints, config)
        self.force = ChunkDecoder(PHASE_DIM, n_fingers, config)

    def forward(self, history: torch.Tensor, phase: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        flat = history.reshape(history.shape[0], -1)
        q_chunk = self.motion(torch.cat([flat, phase], dim=1))
        force_chunk = self.force(phase)
        return q_chunk, force_chunk


def masked_chunk_loss(q_pred: torch.Tensor, q_target: torch.Tensor, force_pred: torch.Tensor,
                      force_target: torch.Tensor, valid: torch.Tensor, lambda_force: float = 1.0) \
        -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """L = L_q + lambda_F · L_F over the valid chunk positions only.

    q_* [B, C, J], force_* [B, C, F_n] (standardised), valid [B, C] (1 where step t+k lies inside the
    demonstration, 0 on terminal padding). Each term is the squared error summed over valid positions
    and dimensions, divided by (number of valid positions × dimensions), not by the chunk length.
    Returns (L, L_q, L_F)."""
    mask = valid.to(q_pred.dtype)
    count = mask.sum().clamp_min(1.0)
    loss_q = (((q_pred - q_target) ** 2).sum(dim=2) * mask).sum() / (count * q_pred.shape[2])
    loss_f = (((force_pred - force_target) ** 2).sum(dim=2) * mask).sum() / (count * force_pred.shape[2])
    return loss_q + lambda_force * loss_f, loss_q, loss_f
