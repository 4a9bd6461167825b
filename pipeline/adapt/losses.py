"""The unsupervised adaptation loss (DESIGN.md section 7, issue 10):

    L = w1 L2D + w2 1(H_max < lambda) L3D + w3 Lprior        (defaults w1 0.02, w2 1, w3 10, lambda 6)

Units and reductions (per person, then the mean over the persons of a batch):
- L2D: sum over views and joints of score * ||project(X_j) - x_vj|| in full-resolution pixels, where
  x_vj is the pseudo-2D detection; joints with score 0 or NaN (missed), and joints that project
  behind a camera, are left out (they contribute 0, not an error).
- L3D: sum over joints of ||X_j - Y_j|| in metres to the pseudo-3D label Y (the model's own
  prediction for that person in the previous epoch); only persons whose label's maximum joint
  entropy is below lambda count; the mean is over those persons (0 when none).
- Lprior = Llength + Lsymmetry + Langle, each weight 1:
  Llength = sum over bones of relu(len - max_len) + relu(min_len - len)  (paper [0.05, 0.7] m),
  Lsymmetry = sum over left/right bone pairs of |len_left - len_right|,
  Langle = relu(<u(knee -> mid(hip, ankle)), f>) per leg + relu(<-u(neck -> nose), f>), where
  f = unit(cross(neck -> mid_hip, neck -> l_shoulder)) is the body's forward direction: a knee
  that bends forward lies in front of its hip-ankle midpoint, and the nose lies in front of the neck.

lambda and the grid. lambda = 6 nats is the paper's threshold for a 64^3 cube, whose uniform
distribution has entropy ln(64^3) = 12.48 nats. Entropy thresholds scale with the size of the
support, so for a G^3 cube the threshold is lambda_G = lambda * ln(G^3) / ln(64^3) = lambda *
ln G / ln 64 (5.0 at 32^3, 4.0 at 16^3): the same fraction of the maximum entropy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from sim.skeleton import BONES15, J15, SYMMETRIC_BONES15

REFERENCE_GRID = 64


def entropy_threshold(lam: float, grid: int, reference_grid: int = REFERENCE_GRID) -> float:
    """The entropy gate for a `grid`^3 cube equivalent to `lam` on a `reference_grid`^3 cube
    (the same fraction of the maximum entropy ln(G^3))."""
    if int(grid) < 2 or int(reference_grid) < 2:
        raise ValueError(f"grid: must be >= 2, got {grid} (reference {reference_grid})")
    return float(lam) * math.log(int(grid)) / math.log(int(reference_grid))


@dataclass
class AdaptLossConfig:
    w2d: float = 0.02            # w1 (the authors' code uses 0.1)
    w3d: float = 1.0             # w2
    wprior: float = 10.0         # w3
    entropy_lambda: float = 6.0  # lambda for a 64^3 cube; scaled to the model's grid (entropy_threshold)
    bone_min: float = 0.05       # m (paper; the authors' code uses 0.1)
    bone_max: float = 0.7        # m

    def __post_init__(self):
        self.validate()

    def validate(self):
        for k in ("w2d", "w3d", "wprior"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{k}: must be >= 0, got {getattr(self, k)}")
        if not self.entropy_lambda > 0:
            raise ValueError(f"entropy_lambda: must be > 0 nats, got {self.entropy_lambda}")
        if not 0 <= self.bone_min < self.bone_max:
            raise ValueError(f"bone_min, bone_max: need 0 <= bone_min < bone_max, got "
                             f"{self.bone_min}, {self.bone_max}")


# --- camera tensors ---------------------------------------------------------------------------
def project_views(joints: torch.Tensor, cameras) -> torch.Tensor:
    """Pixels (B, V, K, 2) of joints (B, K, 3) in each sample's cameras: a batch's
    sim.geometry.CameraTensors (views padded) or `cameras[b]` a list of sim.geometry.Camera per
    sample. Through the project's one camera model (sim.geometry, lens distortion included),
    differentiable in `joints`; NaN behind a camera."""
    from sim.geometry import CameraTensors, stack_cameras

    if not isinstance(cameras, CameraTensors):
        if len(cameras) != joints.shape[0]:
            raise ValueError(f"cameras: {len(cameras)} camera lists for {joints.shape[0]} persons")
        cameras = stack_cameras([list(c) for c in cameras], dtype=joints.dtype, device=joints.device)
    return cameras.to(joints.device, joints.dtype).project(joints)[0]


# --- the three terms ---------------------------------------------------------------------------
def loss_2d(joints: torch.Tensor, cameras, det2d: torch.Tensor) -> torch.Tensor:
    """Per-person L2D (B,): score-weighted pixel distances summed over views and joints.
    det2d (B, V, K, 3) [u, v, score], NaN / score 0 where missing."""
    uv = project_views(joints, cameras)
    det = det2d.to(uv.dtype)
    score = torch.nan_to_num(det[..., 2], nan=0.0)
    ok = (score > 0) & torch.isfinite(det[..., :2]).all(-1) & torch.isfinite(uv).all(-1)
    diff = torch.where(ok[..., None], uv - torch.nan_to_num(det[..., :2]), torch.zeros_like(uv))
    # sqrt(x + eps) - sqrt(eps): finite gradient at a perfect match, exactly 0 there
    dist = torch.sqrt((diff ** 2).sum(-1) + 1e-12) - 1e-6
    return (torch.where(ok, score, torch.zeros_like(score)) * dist).sum(dim=(1, 2))


def loss_3d(joints: torch.Tensor, pseudo: torch.Tensor) -> torch.Tensor:
    """Per-person L3D (B,): summed joint distances (m) to the pseudo-3D label (B, K, 3)."""
    d = joints - pseudo.to(joints.dtype)
    return torch.sqrt((d ** 2).sum(-1) + 1e-12).sum(-1)


def _bones(joints: torch.Tensor, bones) -> torch.Tensor:
    idx = torch.as_tensor(np.asarray(bones), device=joints.device)
    return torch.linalg.vector_norm(joints[:, idx[:, 1]] - joints[:, idx[:, 0]], dim=-1)


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / torch.linalg.vector_norm(v, dim=-1, keepdim=True).clamp(min=1e-9)


def forward_direction(joints: torch.Tensor) -> torch.Tensor:
    """Unit forward direction (B, 3) = cross(neck -> mid_hip, neck -> l_shoulder)."""
    neck = joints[:, J15["neck"]]
    return _unit(torch.linalg.cross(joints[:, J15["mid_hip"]] - neck, joints[:, J15["l_shoulder"]] - neck))


def prior_terms(joints: torch.Tensor, bone_min: float = 0.05, bone_max: float = 0.7) -> dict:
    """Per-person prior terms (each (B,)): length, symmetry and angle (see the module docstring)."""
    lengths = _bones(joints, BONES15)
    length = (torch.relu(lengths - bone_max) + torch.relu(bone_min - lengths)).sum(-1)
    bone_index = {tuple(b): i for i, b in enumerate(BONES15)}
    left = [bone_index[tuple(l)] for l, _ in SYMMETRIC_BONES15]
    right = [bone_index[tuple(r)] for _, r in SYMMETRIC_BONES15]
    symmetry = (lengths[:, left] - lengths[:, right]).abs().sum(-1)
    f = forward_direction(joints)
    angle = torch.zeros_like(length)
    for side in ("l", "r"):
        knee = joints[:, J15[f"{side}_knee"]]
        mid = (joints[:, J15[f"{side}_hip"]] + joints[:, J15[f"{side}_ankle"]]) / 2
        angle = angle + torch.relu((_unit(mid - knee) * f).sum(-1))
    head = _unit(joints[:, J15["nose"]] - joints[:, J15["neck"]])
    angle = angle + torch.relu((-head * f).sum(-1))
    return {"length": length, "symmetry": symmetry, "angle": angle}


def loss_prior(joints: torch.Tensor, bone_min: float = 0.05, bone_max: float = 0.7) -> torch.Tensor:
    """Per-person Lprior (B,) = length + symmetry + angle, each weight 1."""
    t = prior_terms(joints, bone_min, bone_max)
    return t["length"] + t["symmetry"] + t["angle"]


def adaptation_loss(joints: torch.Tensor, cameras, det2d: torch.Tensor, pseudo: torch.Tensor | None,
                    pseudo_entropy: torch.Tensor | None, cfg: AdaptLossConfig, grid: int,
                    terms=("2d", "3d", "prior")) -> tuple[torch.Tensor, dict]:
    """The total loss (scalar) and its parts (floats) for a batch.

    pseudo (B, K, 3) and pseudo_entropy (B,) (the label's maximum joint entropy; NaN or None where a
    person has no label yet) feed the gated L3D with lambda scaled to `grid` (entropy_threshold).
    `terms` selects the ablation ("2d", "3d", "prior")."""
    bad = set(terms) - {"2d", "3d", "prior"}
    if bad or not terms:
        raise ValueError(f"terms: must be a non-empty subset of ('2d', '3d', 'prior'), got {terms}")
    B = joints.shape[0]
    zero = joints.sum() * 0.0
    total, parts = zero, {}
    if "2d" in terms:
        l2d = loss_2d(joints, cameras, det2d).mean()
        total = total + cfg.w2d * l2d
        parts["l2d"] = float(l2d.detach())
    if "3d" in terms:
        gate = torch.zeros(B, dtype=torch.bool, device=joints.device)
        if pseudo is not None and pseudo_entropy is not None:
            h = pseudo_entropy.to(joints.device)
            gate = torch.isfinite(h) & (h < entropy_threshold(cfg.entropy_lambda, grid))
            gate &= torch.isfinite(pseudo).all(-1).all(-1).to(joints.device)
        if gate.any():
            l3d = loss_3d(joints[gate], torch.nan_to_num(pseudo.to(joints.device)[gate])).mean()
        else:
            l3d = zero
        total = total + cfg.w3d * l3d
        parts["l3d"] = float(l3d.detach())
        parts["gated"] = int(gate.sum())
    if "prior" in terms:
        lp = loss_prior(joints, cfg.bone_min, cfg.bone_max).mean()
        total = total + cfg.wprior * lp
        parts["lprior"] = float(lp.detach())
    parts["total"] = float(total.detach())
    return total, parts
