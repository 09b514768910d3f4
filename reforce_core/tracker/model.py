"""The ReForce policy network (torch; training only) and its loss.

Per-finger MLP (paper, appendix "Training Configuration"): the non-thumb
fingers share one [128, 128] ReLU trunk with a [64] ReLU head per finger; the
thumb has its own [128, 128] trunk and [64] head. Every trunk sees the full
(standardised) input vector. Each head outputs its finger's D_i joints; the
output is bounded per joint by tanh scaling:

    Δq = max_joint_update_rad · tanh(raw),   max_joint_update_rad = 0.088 rad,

so |Δq| ≤ 0.088 rad for any input (strictly less in exact arithmetic; a
float32 tanh may round to 1). Finger groups and joint counts come from the
HandSpec (``FingerLayout``).

State-dict layout (read by ``numpy_policy``): ``trunks.<name>.<k>.weight`` /
``.bias`` and ``heads.<finger>.<k>.weight`` / ``.bias``, with k the index of
a Linear layer in its ``nn.Sequential`` (ReLUs between).
"""
from __future__ import annotations

import torch
from torch import nn

from reforce_core.tracker.layout import FingerLayout


def _mlp(widths: list[int], final_relu: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if final_relu or i < len(widths) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ReForcePolicy(nn.Module):
    """Standardised input [B, D_in] → bounded joint update Δq [B, J] (rad)."""

    def __init__(self, layout: FingerLayout, input_dim: int, trunk_widths: tuple[int, ...],
                 head_widths: tuple[int, ...], max_joint_update_rad: float):
        super().__init__()
        self.layout = layout
        self.input_dim = int(input_dim)
        self.max_joint_update_rad = float(max_joint_update_rad)
        self.trunks = nn.ModuleDict({name: _mlp([self.input_dim, *trunk_widths], final_relu=True)
                                     for name in layout.trunk_names})
        self.heads = nn.ModuleDict({finger: _mlp([trunk_widths[-1], *head_widths, len(joints)], final_relu=False)
                                    for finger, joints in zip(layout.finger_names, layout.finger_joint_indices)})
        order = layout.output_order
        inverse = [0] * len(order)
        for row, joint in enumerate(order):
            inverse[joint] = row
        self._identity_order = order == list(range(len(order)))
        self.register_buffer("_joint_rows", torch.tensor(inverse, dtype=torch.long), persistent=False)

    def raw_output(self, x: torch.Tensor) -> torch.Tensor:
        """Pre-tanh head outputs in joint order [B, J]."""
        features = {name: trunk(x) for name, trunk in self.trunks.items()}
        out = torch.cat([self.heads[finger](features[trunk])
                         for finger, trunk in zip(self.layout.finger_names, self.layout.finger_trunk)], dim=-1)
        return out if self._identity_order else out.index_select(-1, self._joint_rows)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.max_joint_update_rad * torch.tanh(self.raw_output(x))


def finger_joint_weights(layout: FingerLayout, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Per-joint loss weight 1 / (n_fingers · D_i): MSE averaged within a finger, then equally over fingers."""
    weights = torch.zeros(layout.n_joints, dtype=dtype)
    n_fingers = len(layout.finger_joint_indices)
    for joints in layout.finger_joint_indices:
        weights[list(joints)] = 1.0 / (n_fingers * len(joints))
    return weights


def finger_balanced_mse(predicted: torch.Tensor, target: torch.Tensor, joint_weights: torch.Tensor) -> torch.Tensor:
    """(1/n_fingers) Σ_i (1/D_i) ||Δq^(i) − Δq̂^(i)||², averaged over the batch (rad²)."""
    return ((predicted - target) ** 2 * joint_weights).sum(dim=-1).mean()

