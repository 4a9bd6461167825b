import math

import numpy as np
import torch

from pipeline.pose.softargmax import max_entropy, soft_argmax
from pipeline.pose.volume import CubeConfig, cube_offsets


def _grid(G):
    return torch.from_numpy(cube_offsets(CubeConfig(grid=G)).astype(np.float32))


def test_delta_volume_gives_exact_voxel_and_zero_entropy():
    G = 16
    grid = _grid(G)
    vol = torch.zeros(1, 2, G, G, G)
    vol[0, 0, 3, 9, 12] = 1.0
    vol[0, 1, 15, 0, 7] = 1.0
    joints, ent = soft_argmax(vol, grid, beta=100.0)
    assert torch.allclose(joints[0, 0], grid[3, 9, 12], atol=1e-5)
    assert torch.allclose(joints[0, 1], grid[15, 0, 7], atol=1e-5)
    assert (ent < 1e-3).all()


def test_uniform_volume_gives_centre_and_max_entropy():
    G = 12
    joints, ent = soft_argmax(torch.full((2, 3, G, G, G), 0.37), _grid(G), beta=100.0)
    assert torch.allclose(joints, torch.zeros_like(joints), atol=1e-5)
    assert torch.allclose(ent, torch.full_like(ent, math.log(G ** 3)), atol=1e-4)
    assert max_entropy(64) == np.float64(3 * math.log(64))
    assert abs(max_entropy(64) - 12.48) < 0.01


def test_soft_peak_gives_sub_voxel_position_and_gradients():
    G = 8
    grid = _grid(G)
    vol = torch.zeros(1, 1, G, G, G)
    vol[0, 0, 2, 2, 2] = vol[0, 0, 3, 2, 2] = 0.5   # two equal neighbours -> midway
    vol.requires_grad_(True)
    joints, ent = soft_argmax(vol, grid, beta=100.0)
    mid = (grid[2, 2, 2] + grid[3, 2, 2]) / 2
    assert torch.allclose(joints[0, 0], mid, atol=1e-4)
    assert abs(ent.item() - math.log(2)) < 1e-3
    joints.sum().backward()
    assert vol.grad is not None and torch.isfinite(vol.grad).all()


def test_beta_controls_sharpness():
    G = 8
    vol = torch.rand(1, 1, G, G, G, generator=torch.Generator().manual_seed(0))
    _, sharp = soft_argmax(vol, _grid(G), beta=100.0)
    _, soft = soft_argmax(vol, _grid(G), beta=1.0)
    assert sharp.item() < soft.item()


def _autograd_reference(volume, grid, beta):
    """The read-out as plain autograd ops (what the hand-written gradient must equal)."""
    B, K = volume.shape[:2]
    log_q = torch.log_softmax(beta * volume.reshape(B, K, -1), dim=-1)
    q = log_q.exp()
    pts = grid.reshape(-1 if grid.dim() == 5 else 1, grid[..., 0].numel() // (B if grid.dim() == 5 else 1), 3)
    pts = pts.to(volume.dtype).expand(B, -1, -1)
    return torch.bmm(q, pts), -(q * log_q).sum(-1)


def test_hand_written_gradient_passes_gradcheck():
    G = 4
    gen = torch.Generator().manual_seed(1)
    vol = (0.05 * torch.randn(2, 3, G, G, G, generator=gen, dtype=torch.float64)).requires_grad_(True)
    grid = _grid(G).double()
    assert torch.autograd.gradcheck(lambda v: soft_argmax(v, grid, beta=3.0), (vol,))
    batched = grid.expand(2, G, G, G, 3).contiguous()   # per-sample node positions (B, G, G, G, 3)
    assert torch.autograd.gradcheck(lambda v: soft_argmax(v, batched, beta=3.0), (vol,))


def test_float32_read_out_and_gradients_match_autograd_at_a_training_grid():
    """At the study's grid (32^3) and beta (100), float32, both outputs used by a loss: the
    joints, the entropies and the volume's gradient agree with autograd's to float32 precision,
    also for a channels-last volume (the layout FastV2V's layers use)."""
    G, gen = 32, torch.Generator().manual_seed(2)
    grid = _grid(G)
    for scale in (0.002, 0.05, 0.5):    # nearly flat, the study's entropies (~3-6 nats), one-hot
        base = scale * torch.randn(2, 15, G, G, G, generator=gen)
        w_joints, w_entropy = torch.randn(2, 15, 3, generator=gen), torch.randn(2, 15, generator=gen)
        results = []
        for fn, layout in ((_autograd_reference, torch.contiguous_format), (soft_argmax, torch.contiguous_format),
                           (soft_argmax, torch.channels_last_3d)):
            vol = base.clone().contiguous(memory_format=layout).requires_grad_(True)
            joints, entropy = fn(vol, grid, 100.0)
            ((joints * w_joints).sum() + (entropy * w_entropy).sum()).backward()
            results.append((joints.detach(), entropy.detach(), vol.grad))
        ref = results[0]
        for got in results[1:]:
            assert torch.allclose(got[0], ref[0], atol=2e-5)
            assert torch.allclose(got[1], ref[1], atol=5e-4)
            assert (got[1] >= 0).all()
            assert (got[2] - ref[2]).abs().max() <= 1e-3 * ref[2].abs().max()


def test_empty_batch_and_unused_outputs():
    G = 4
    joints, entropy = soft_argmax(torch.zeros(0, 15, G, G, G), _grid(G))
    assert joints.shape == (0, 15, 3) and entropy.shape == (0, 15)
    vol = torch.randn(1, 2, G, G, G, requires_grad=True)
    joints, _ = soft_argmax(vol, _grid(G))
    joints.sum().backward()          # the entropy unused: its gradient arrives as None
    assert torch.isfinite(vol.grad).all()
