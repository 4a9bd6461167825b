"""Soft-argmax read-out over the cube, with each joint's entropy (DESIGN.md section 7).

q = softmax(beta * volume) over all G^3 nodes of a joint's channel; the joint is sum q * node
position and its entropy H = -sum q ln q (0 for a single peak, ln(G^3) for a flat volume: 12.48 nats
at 64^3). Entropy is the confidence signal the adaptation stage thresholds.
"""
from __future__ import annotations

import math

import torch


def soft_argmax(volume: torch.Tensor, grid: torch.Tensor, beta: float = 100.0):
    """volume (B, K, G, G, G) scores; grid (B, G, G, G, 3) or (G, G, G, 3) node positions.

    Returns (joints (B, K, 3), entropy (B, K)). Differentiable in `volume`."""
    if volume.dim() != 5:
        raise ValueError(f"volume: expected (B, K, G, G, G), got {tuple(volume.shape)}")
    B, K = volume.shape[:2]
    logits = beta * volume.reshape(B, K, -1)
    log_q = torch.log_softmax(logits, dim=-1)
    q = log_q.exp()
    pts = grid.reshape(-1 if grid.dim() == 5 else 1, grid.shape[-4] * grid.shape[-3] * grid.shape[-2], 3)
    pts = pts.to(volume.dtype).expand(B, -1, -1)
    joints = torch.bmm(q, pts)
    entropy = -(q * log_q).sum(-1)
    return joints, entropy


def max_entropy(grid_size: int) -> float:
    """Entropy of a uniform distribution over the cube, ln(G^3) nats."""
    return 3.0 * math.log(grid_size)
