"""Soft-argmax read-out over the cube, with each joint's entropy (DESIGN.md section 7).

q = softmax(beta * volume) over all G^3 nodes of a joint's channel; the joint is sum q * node
position and its entropy H = -sum q ln q (0 for a single peak, ln(G^3) for a flat volume: 12.48 nats
at 64^3). Entropy is the confidence signal the adaptation stage thresholds.

The read-out is one autograd Function with its gradient written out, because on a CPU it was a
third of a training step of the fast network: autograd through log_softmax, exp, q * ln q and the
weighted sum keeps five (B, K, G^3) tensors and makes about twice as many passes over them
(measured, `python -m pipeline.pose.bench`, docs/pose.md). With z = beta * volume - max and
lse = ln sum exp z:
    H = lse - sum q z                       (z shifted by its maximum: small terms, float32-safe)
    dJ/dz_i = q_i (p_i - J),   dH/dz_i = -q_i (z_i - lse + H)
"""
from __future__ import annotations

import math

import torch
from torch.autograd.function import once_differentiable


class _SoftArgmaxEntropy(torch.autograd.Function):
    @staticmethod
    def forward(ctx, volume, pts, beta: float):
        (B, K), N = volume.shape[:2], pts.shape[1]
        # one pass from the network's layout (channels-last from FastV2V) into contiguous (B, K, N)
        z = torch.empty((B, K, N), dtype=volume.dtype, device=volume.device)
        torch.mul(volume, beta, out=z.view(volume.shape))
        z -= z.amax(-1, keepdim=True)              # z <= 0, maximum 0: exp cannot overflow
        q = z.exp()
        total = q.sum(-1, keepdim=True)
        q /= total
        joints = torch.bmm(q, pts)
        lse = total.log().squeeze(-1)              # in [0, ln N]
        qz = torch.bmm(q.view(B * K, 1, N), z.view(B * K, N, 1)).view(B, K)
        entropy = (lse - qz).clamp_min(0.0)        # >= 0 exactly, also after rounding
        ctx.save_for_backward(q, z, pts, joints, qz)
        ctx.beta, ctx.shape = float(beta), volume.shape
        return joints, entropy

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_joints, grad_entropy):
        q, z, pts, joints, qz = ctx.saved_tensors
        beta = ctx.beta
        B, K = q.shape[:2]
        if grad_joints is None:
            grad_joints = torch.zeros_like(joints)
        if grad_entropy is None:
            grad_entropy = torch.zeros((B, K), dtype=q.dtype, device=q.device)
        gj, gh = grad_joints * beta, grad_entropy * beta
        # beta q_i [p_i . gJ - J . gJ - gH (z_i - lse + H)], and lse - H = sum q z
        grad = torch.bmm(gj, pts.transpose(1, 2))
        grad.addcmul_(z, gh[..., None], value=-1.0)
        grad.sub_(((joints * gj).sum(-1) - gh * qz)[..., None]).mul_(q)
        return grad.view(ctx.shape), None, None


def soft_argmax(volume: torch.Tensor, grid: torch.Tensor, beta: float = 100.0):
    """volume (B, K, G, G, G) scores; grid (B, G, G, G, 3) or (G, G, G, 3) node positions.

    Returns (joints (B, K, 3), entropy (B, K)). Differentiable in `volume` (first order)."""
    if volume.dim() != 5:
        raise ValueError(f"volume: expected (B, K, G, G, G), got {tuple(volume.shape)}")
    B = volume.shape[0]
    pts = grid.reshape(-1 if grid.dim() == 5 else 1, grid.shape[-4] * grid.shape[-3] * grid.shape[-2], 3)
    pts = pts.to(volume.dtype).expand(B, -1, -1)
    return _SoftArgmaxEntropy.apply(volume, pts, float(beta))


def max_entropy(grid_size: int) -> float:
    """Entropy of a uniform distribution over the cube, ln(G^3) nats."""
    return 3.0 * math.log(grid_size)
