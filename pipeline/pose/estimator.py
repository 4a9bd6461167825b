"""PoseEstimator: a volumetric network plus the cube geometry and the soft-argmax read-out.

forward(occupancy, heatmaps, center) -> (joints (B, K, 3) world metres, entropy (B, K) nats).
The network scores the cube's nodes; joints are the soft-argmax node positions plus the centre.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from pipeline.pose.nets import PoseModelConfig, build_model, input_channels
from pipeline.pose.softargmax import soft_argmax
from pipeline.pose.volume import CubeConfig, cube_offsets


class PoseEstimator(nn.Module):
    def __init__(self, model: PoseModelConfig, cube: CubeConfig):
        super().__init__()
        # both networks halve the grid twice (paper: two pools; fast: strided stem + pool)
        if cube.grid % 4:
            raise ValueError(f"grid: must be divisible by 4 for model {model.name!r}, got {cube.grid}")
        self.model_cfg, self.cube_cfg = model, cube
        self.net = build_model(model, lidar_channels=cube.lidar_channels)
        self.register_buffer("offsets", torch.from_numpy(cube_offsets(cube).astype(np.float32)),
                             persistent=False)

    @property
    def uses_lidar(self) -> bool:
        return input_channels(self.model_cfg.modality, self.model_cfg.num_joints)[0] > 0

    @property
    def uses_camera(self) -> bool:
        return input_channels(self.model_cfg.modality, self.model_cfg.num_joints)[1] > 0

    def forward(self, occupancy: torch.Tensor, heatmaps: torch.Tensor, center: torch.Tensor):
        scores = self.net(occupancy, heatmaps)
        rel, entropy = soft_argmax(scores, self.offsets, beta=self.model_cfg.beta)
        return rel + center[:, None, :].to(rel.dtype), entropy
