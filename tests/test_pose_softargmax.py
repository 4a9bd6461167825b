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
