"""Volumetric pose networks: the paper's three-V2V fusion net and the CPU-efficient default.

Both map the per-person input volumes to K joint score volumes on the input grid; the read-out
(soft-argmax with entropy) is shared (pipeline.pose.softargmax). Modalities:
  fused        LiDAR features (cube.lidar_features: occupancy 1 ch, coords 4, stats 5) + back-projected
               heatmaps (K ch)
  lidar_only   LiDAR features only
  camera_only  heatmaps only

`paper` (PaperV2VFusion): faithful to LiCamPose / VoxelPose's V2V: a heatmap branch V2V(K->32),
a LiDAR branch V2V(1->32) and a fusion V2V(64->K). A single-modality variant keeps its one branch
and the fusion V2V (32->K). Each V2V: Conv7^3(16)+BN+ReLU, Res(16->32), [skip Res(32)], pool,
Res(32->64), [skip Res(64)], pool, Res(64->128), Res(128), Res(128), up(128->64)+skip, Res(64),
up(64->32)+skip, Conv1(32->out). ~10.15 M parameters (fused, K=15) at any grid.

`fast` (FastV2V): early fusion (inputs concatenated), one small encoder-decoder whose first layer
is a strided 3^3 convolution, so all the expensive work runs at G/2 and G/4; a transposed conv
brings scores back to the full grid for the sub-voxel soft-argmax. Measurements: docs/pose.md.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn

MODALITIES = ("fused", "lidar_only", "camera_only")


def input_channels(modality: str, num_joints: int, lidar_channels: int = 1) -> tuple[int, int]:
    """(LiDAR channels, heatmap channels) that a modality feeds the network (`lidar_channels`:
    the cube's LiDAR features, pipeline.pose.volume.LIDAR_FEATURES)."""
    if modality == "fused":
        return lidar_channels, num_joints
    if modality == "lidar_only":
        return lidar_channels, 0
    if modality == "camera_only":
        return 0, num_joints
    raise ValueError(f"modality: must be one of {MODALITIES}, got {modality!r}")


# --- V2V building blocks (as in V2V-PoseNet / VoxelPose) ----------------------------------------
class Basic3D(nn.Sequential):
    def __init__(self, cin, cout, k, stride=1):
        super().__init__(nn.Conv3d(cin, cout, k, stride=stride, padding=(k - 1) // 2, bias=True),
                         nn.BatchNorm3d(cout), nn.ReLU(inplace=True))


class Res3D(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.res = nn.Sequential(nn.Conv3d(cin, cout, 3, padding=1), nn.BatchNorm3d(cout),
                                 nn.ReLU(inplace=True), nn.Conv3d(cout, cout, 3, padding=1),
                                 nn.BatchNorm3d(cout))
        self.skip = (nn.Identity() if cin == cout else
                     nn.Sequential(nn.Conv3d(cin, cout, 1), nn.BatchNorm3d(cout)))

    def forward(self, x):
        return torch.relu(self.res(x) + self.skip(x))


class Up3D(nn.Sequential):
    def __init__(self, cin, cout):
        super().__init__(nn.ConvTranspose3d(cin, cout, 2, stride=2), nn.BatchNorm3d(cout),
                         nn.ReLU(inplace=True))


class V2V(nn.Module):
    """One V2V encoder-decoder. Grid must be divisible by 4."""

    def __init__(self, cin, cout):
        super().__init__()
        self.front = nn.Sequential(Basic3D(cin, 16, 7), Res3D(16, 32))
        self.skip1, self.skip2 = Res3D(32, 32), Res3D(64, 64)
        self.pool = nn.MaxPool3d(2)
        self.enc1, self.enc2 = Res3D(32, 64), Res3D(64, 128)
        self.mid, self.dec2 = Res3D(128, 128), Res3D(128, 128)
        self.up2, self.dec1, self.up1 = Up3D(128, 64), Res3D(64, 64), Up3D(64, 32)
        self.out = nn.Conv3d(32, cout, 1)

    def forward(self, x):
        x = self.front(x)
        s1 = self.skip1(x)
        x = self.enc1(self.pool(x))
        s2 = self.skip2(x)
        x = self.enc2(self.pool(x))
        x = self.up2(self.dec2(self.mid(x))) + s2
        x = self.up1(self.dec1(x)) + s1
        return self.out(x)


class PaperV2VFusion(nn.Module):
    """The LiCamPose network (three V2V nets for `fused`, two for a single modality)."""

    def __init__(self, num_joints: int = 15, modality: str = "fused", lidar_channels: int = 1, **_):
        super().__init__()
        self.lidar_ch, self.heat_ch = input_channels(modality, num_joints, lidar_channels)
        self.modality = modality
        self.heat_branch = V2V(self.heat_ch, 32) if self.heat_ch else None
        self.lidar_branch = V2V(self.lidar_ch, 32) if self.lidar_ch else None
        self.fusion = V2V(32 * (bool(self.heat_ch) + bool(self.lidar_ch)), num_joints)

    def forward(self, occupancy: torch.Tensor, heatmaps: torch.Tensor) -> torch.Tensor:
        feats = []
        if self.heat_branch is not None:
            feats.append(self.heat_branch(heatmaps))
        if self.lidar_branch is not None:
            feats.append(self.lidar_branch(occupancy))
        return self.fusion(torch.cat(feats, 1))


class FastV2V(nn.Module):
    """CPU-efficient encoder-decoder: strided 3^3 stem (G -> G/2), Res blocks at G/2 and G/4,
    one skip, transposed-conv output at G. `width` sets the channel count (default 16)."""

    def __init__(self, num_joints: int = 15, modality: str = "fused", width: int = 16,
                 lidar_channels: int = 1, **_):
        super().__init__()
        self.lidar_ch, self.heat_ch = input_channels(modality, num_joints, lidar_channels)
        self.modality = modality
        w = int(width)
        self.stem = Basic3D(self.lidar_ch + self.heat_ch, w, 3, stride=2)
        self.enc1 = Res3D(w, w)
        self.pool = nn.MaxPool3d(2)
        self.enc2 = Res3D(w, 2 * w)
        self.mid = Res3D(2 * w, 2 * w)
        self.up = Up3D(2 * w, w)
        self.dec = Res3D(w, w)
        self.out = nn.ConvTranspose3d(w, num_joints, 2, stride=2)
        # Zero-initialised scores start the soft-argmax flat (beta = 100 times random scores is
        # already near one-hot, whose gradients vanish); measured: with default init the L1 loss
        # barely moved in 3 short epochs, with zero init it trains from the first step.
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, occupancy: torch.Tensor, heatmaps: torch.Tensor) -> torch.Tensor:
        parts = []
        if self.lidar_ch:
            parts.append(occupancy)
        if self.heat_ch:
            parts.append(heatmaps)
        # The body runs channels-last (oneDNN's 3D convolutions, their backward above all, are
        # faster in that layout for these narrow layers on a CPU); the stem's wide input and the
        # full-grid output stay channels-first, where a layout change would cost more than it saves
        # (measured: a training step 20.5 -> 17.6 ms per sample, docs/pose.md).
        x = self.stem(torch.cat(parts, 1)).contiguous(memory_format=torch.channels_last_3d)
        s = self.enc1(x)
        x = self.mid(self.enc2(self.pool(s)))
        x = self.dec(self.up(x) + s)
        return self.out(x.contiguous())


MODELS: dict[str, type[nn.Module]] = {"paper": PaperV2VFusion, "fast": FastV2V}


@dataclass
class PoseModelConfig:
    name: str = "fast"             # key of MODELS
    modality: str = "fused"        # fused | lidar_only | camera_only
    num_joints: int = 15
    width: int = 16                # FastV2V channel width (ignored by `paper`)
    beta: float = 100.0            # soft-argmax sharpness (paper: 100)

    def __post_init__(self):
        self.validate()

    def validate(self):
        if self.name not in MODELS:
            raise ValueError(f"name: unknown model {self.name!r}; choose from {sorted(MODELS)}")
        input_channels(self.modality, self.num_joints)
        if self.num_joints < 1:
            raise ValueError(f"num_joints: must be >= 1, got {self.num_joints}")
        if self.width < 1:
            raise ValueError(f"width: must be >= 1, got {self.width}")
        if not self.beta > 0:
            raise ValueError(f"beta: must be > 0, got {self.beta}")

    def to_dict(self) -> dict:
        return asdict(self)


def build_model(cfg: PoseModelConfig, lidar_channels: int = 1) -> nn.Module:
    return MODELS[cfg.name](num_joints=cfg.num_joints, modality=cfg.modality, width=cfg.width,
                            lidar_channels=lidar_channels)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
