"""Anny bodies: phenotypes, colours, fast batched posing, joints15 / coco17, vertex body parts.

Frames. Anny's native frame is already z up and metric, with the body facing -y and its left
(".L" bones) on +x, the origin near the pelvis. `_to_rest_frame` is the ONE place that maps it to
the avatar rest frame used here: same axes, translated so that the soles touch z = 0 and the
pelvis (anny's root bone head) sits on the z axis. The motion representation (sim.motion.joints)
uses SMPL's canonical body frame (x left, y up, z forward); `SMPL_TO_ANNY` is the change of
basis between the two, applied only inside `AvatarSet.pose`.

Posing. Anny's ~100-bone rig is driven by the 22 SMPL body joints: each anny bone belongs to one
joint's segment (fingers follow the wrist, twist bones follow their parent, ...), so every bone of
a segment shares one rigid transform and linear blend skinning collapses to 22 transforms with the
skinning weights summed per segment. The rest-shape work (phenotype blendshapes) is done once per
avatar when the set is built; a frame is then a 22-joint forward kinematics plus one batched
(V, 22) x (22, 12) product, ~ a few ms for 10 people.

Rest-pose difference. Anny rests in an A-pose (arms ~45 deg down, elbows slightly bent); SMPL's
zero pose is a T-pose. Per avatar, `tpose` holds the world-aligned rotation of each segment that
takes anny's rest to the T-pose (arms horizontal, legs straight down), so a zero SMPL pose gives a
T-pose anny body and SMPL joint angles mean the same thing on both rigs.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from sim.motion.joints import NUM_JOINTS, SJ, SMPL_PARENTS
from sim.rng import rng_for
from sim.skeleton import COCO17, J15, JOINTS15, neck_from_shoulders

# SMPL canonical (x left, y up, z forward) -> anny rest (x left, z up, -y forward); columns are
# the images of the SMPL axes.
SMPL_TO_ANNY = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

# The anny bone whose head is each SMPL joint's pivot; every other bone follows its nearest
# ancestor listed here (anny 0.6.2 default "anny" rig).
ANNY_PIVOT_BONE = {
    "pelvis": "root", "l_hip": "upperleg01.L", "r_hip": "upperleg01.R", "spine1": "spine04",
    "l_knee": "lowerleg01.L", "r_knee": "lowerleg01.R", "spine2": "spine02",
    "l_ankle": "foot.L", "r_ankle": "foot.R", "spine3": "spine01", "l_foot": "toe3-1.L",
    "r_foot": "toe3-1.R", "neck": "neck01", "l_collar": "clavicle.L", "r_collar": "clavicle.R",
    "head": "head", "l_shoulder": "upperarm01.L", "r_shoulder": "upperarm01.R",
    "l_elbow": "lowerarm01.L", "r_elbow": "lowerarm01.R", "l_wrist": "wrist.L",
    "r_wrist": "wrist.R",
}
# Extra bones that start a segment without being its pivot (all toes rotate with the ball joint).
_EXTRA_SEGMENT_ROOTS = {f"toe{k}-1.{s}": ("l_foot" if s == "L" else "r_foot")
                        for k in (1, 2, 4, 5) for s in ("L", "R")}
# Bone (head) that the hand's T-pose direction points to from the wrist.
_HAND_TIP_BONE = {"l_wrist": "finger3-1.L", "r_wrist": "finger3-1.R"}

# T-pose direction (anny frame) of the segment that starts at each joint; others inherit.
_TPOSE_DIRECTION = {
    "l_shoulder": (1, 0, 0), "l_elbow": (1, 0, 0), "l_wrist": (1, 0, 0),
    "r_shoulder": (-1, 0, 0), "r_elbow": (-1, 0, 0), "r_wrist": (-1, 0, 0),
    "l_hip": (0, 0, -1), "l_knee": (0, 0, -1), "r_hip": (0, 0, -1), "r_knee": (0, 0, -1),
}
_SEGMENT_CHILD = {"l_shoulder": "l_elbow", "l_elbow": "l_wrist", "r_shoulder": "r_elbow",
                  "r_elbow": "r_wrist", "l_hip": "l_knee", "l_knee": "l_ankle",
                  "r_hip": "r_knee", "r_knee": "r_ankle"}

PART_NAMES = ("head", "torso", "l_upper_arm", "l_forearm", "l_hand", "r_upper_arm",
              "r_forearm", "r_hand", "l_thigh", "l_shin", "l_foot", "r_thigh", "r_shin",
              "r_foot")
_PART_OF_JOINT = {
    "pelvis": "torso", "spine1": "torso", "spine2": "torso", "spine3": "torso",
    "l_collar": "torso", "r_collar": "torso", "neck": "head", "head": "head",
    "l_shoulder": "l_upper_arm", "l_elbow": "l_forearm", "l_wrist": "l_hand",
    "r_shoulder": "r_upper_arm", "r_elbow": "r_forearm", "r_wrist": "r_hand",
    "l_hip": "l_thigh", "l_knee": "l_shin", "l_ankle": "l_foot", "l_foot": "l_foot",
    "r_hip": "r_thigh", "r_knee": "r_shin", "r_ankle": "r_foot", "r_foot": "r_foot",
}
# Clothing regions for the per-vertex colours.
_SHIRT_PARTS = ("torso", "l_upper_arm", "r_upper_arm")
_TROUSER_PARTS = ("l_thigh", "l_shin", "r_thigh", "r_shin")
_SHOE_PARTS = ("l_foot", "r_foot")

# anny's COCO regressor labels for the COCO-17 order of sim.skeleton.
_ANNY_COCO_LABEL = {"nose": "nose", "l_eye": "left_eye", "r_eye": "right_eye",
                    "l_ear": "left_ear", "r_ear": "right_ear"}
for _side, _long in (("l", "left"), ("r", "right")):
    for _j in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
        _ANNY_COCO_LABEL[f"{_side}_{_j}"] = f"{_long}_{_j}"

# joints15 from the SMPL pivots (neck, nose and mid_hip are handled separately: neck = the midpoint
# of the two shoulder joints, the project's one definition (docs/dataset.md), as ViTPose/COCO data
# and the 2D estimator have it; SMPL's neck pivot sits ~0.05 box diagonals above that line).
_J15_FROM_PIVOT = {"l_shoulder": "l_shoulder", "l_elbow": "l_elbow", "l_wrist": "l_wrist",
                   "l_hip": "l_hip", "l_knee": "l_knee", "l_ankle": "l_ankle",
                   "r_shoulder": "r_shoulder", "r_elbow": "r_elbow", "r_wrist": "r_wrist",
                   "r_hip": "r_hip", "r_knee": "r_knee", "r_ankle": "r_ankle"}

_CHILD_AGE_YEARS = 17.0


@dataclass
class AvatarConfig:
    """How the people look. Ages in years; other phenotype ranges in anny's [0, 1] units."""
    adult_age_years: tuple[float, float] = (18.0, 75.0)
    child_age_years: tuple[float, float] = (6.0, 17.0)
    child_fraction: float = 0.1        # share of children (basketball default: mostly adults)
    female_fraction: float = 0.5
    height_variety: float = 1.0        # 1 = anny's calibrated height spread at that age, 0 = mean
    weight_range: tuple[float, float] = (0.3, 0.8)
    muscle_range: tuple[float, float] = (0.3, 0.8)
    proportions_range: tuple[float, float] = (0.3, 0.7)
    skin_tones: tuple[tuple[float, float, float], ...] = (
        (0.96, 0.80, 0.69), (0.88, 0.67, 0.52), (0.76, 0.57, 0.42), (0.55, 0.38, 0.26),
        (0.36, 0.24, 0.16))

    def __post_init__(self):
        self.validate()

    def validate(self):
        for key in ("adult_age_years", "child_age_years", "weight_range", "muscle_range",
                    "proportions_range"):
            lo, hi = getattr(self, key)
            if not lo <= hi:
                raise ValueError(f"{key}: lower bound {lo} exceeds upper bound {hi}")
            if key.endswith("range") and not (0.0 <= lo and hi <= 1.0):
                raise ValueError(f"{key}: must lie in [0, 1], got ({lo}, {hi})")
        if self.adult_age_years[0] < _CHILD_AGE_YEARS or self.adult_age_years[1] > 100:
            raise ValueError(f"adult_age_years: must lie in [{_CHILD_AGE_YEARS}, 100]")
        if self.child_age_years[0] < 2 or self.child_age_years[1] > _CHILD_AGE_YEARS:
            raise ValueError(f"child_age_years: must lie in [2, {_CHILD_AGE_YEARS}]")
        for key in ("child_fraction", "female_fraction"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"{key}: must lie in [0, 1]")
        if self.height_variety < 0:
            raise ValueError("height_variety: must be >= 0")
        if len(self.skin_tones) == 0:
            raise ValueError("skin_tones: need at least one colour")


@dataclass
class Phenotypes:
    """Sampled look of N avatars: anny phenotype parameters plus colours."""
    params: np.ndarray        # (N, 6) in anny's phenotype_labels order
    labels: tuple[str, ...]
    age_years: np.ndarray     # (N,)
    female: np.ndarray        # (N,) bool
    shirt: np.ndarray         # (N, 3) RGB in [0, 1]
    trousers: np.ndarray      # (N, 3)
    skin: np.ndarray          # (N, 3)
    shoes: np.ndarray         # (N, 3)

    def __len__(self):
        return len(self.params)


@dataclass
class PosedBodies:
    vertices: np.ndarray   # (P, V, 3) float32 world frame
    joints15: np.ndarray   # (P, 15, 3) float32
    coco17: np.ndarray     # (P, 17, 3) float32
    pivots: np.ndarray     # (P, 22, 3) float32 world positions of the SMPL joint pivots


def anny_cache_dir() -> str:
    """Where anny keeps its built model data (~1 GB, built on first use, ~1-2 min on 2 cores)."""
    from anny.paths import get_anny_cache_path

    return str(get_anny_cache_path())


@functools.lru_cache(maxsize=1)
def load_anny_model():
    """The shared anny full-body model (default rig and topology, float64, no grad).

    The first call on a fresh machine builds anny's cache (ANNY_CACHE_DIR, default
    ~/.cache/anny); later processes load it in well under a second."""
    import torch

    import anny

    # Dense LBS: only the rest shapes are taken from anny (posing is done here), and it avoids
    # compiling NVIDIA Warp kernels on a fresh machine.
    model = anny.Anny(rig="anny", topology="anny", skinning_method="lbs")
    model.requires_grad_(False)
    return model


@dataclass
class _RigTables:
    """Phenotype-independent tables derived once from the anny rig."""
    faces: np.ndarray              # (F, 3) int32
    segment_weights: np.ndarray    # (V, 22) float32, rows sum to 1
    vertex_part: np.ndarray        # (V,) int16 index into PART_NAMES
    pivot_bone: np.ndarray         # (22,) anny bone index of each joint's pivot
    hand_tip_bone: dict            # joint name -> anny bone index
    coco_regressor: np.ndarray     # (17, V) float32
    phenotype_labels: tuple


def _bone_segments(labels, parents) -> np.ndarray:
    """SMPL joint index of each anny bone: its own if it is a pivot, else its parent's."""
    pivot_of = {bone: SJ[j] for j, bone in ANNY_PIVOT_BONE.items()}
    pivot_of.update({bone: SJ[j] for bone, j in _EXTRA_SEGMENT_ROOTS.items()})
    missing = [b for b in pivot_of if b not in labels]
    if missing:
        raise ValueError(f"anny rig: bones {missing} not found; the SMPL->anny map needs them")
    seg = np.full(len(labels), -1, dtype=np.int64)
    for i, label in enumerate(labels):  # anny lists parents before children
        if label in pivot_of:
            seg[i] = pivot_of[label]
        else:
            seg[i] = seg[parents[i]] if parents[i] >= 0 else 0
    return seg


@functools.lru_cache(maxsize=1)
def _rig_tables() -> _RigTables:
    import anny

    model = load_anny_model()
    labels, parents = list(model.bone_labels), list(model.bone_parents)
    seg = _bone_segments(labels, parents)
    idx = model.vertex_bone_indices.cpu().numpy()
    w = model.vertex_bone_weights.cpu().numpy()
    V = idx.shape[0]
    weights = np.zeros((V, NUM_JOINTS), dtype=np.float64)
    np.add.at(weights, (np.repeat(np.arange(V), idx.shape[1]), seg[idx].ravel()), w.ravel())
    weights /= np.maximum(weights.sum(1, keepdims=True), 1e-12)
    joint_part = np.array([PART_NAMES.index(_PART_OF_JOINT[j]) for j in
                           ("pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2",
                            "l_ankle", "r_ankle", "spine3", "l_foot", "r_foot", "neck",
                            "l_collar", "r_collar", "head", "l_shoulder", "r_shoulder",
                            "l_elbow", "r_elbow", "l_wrist", "r_wrist")])
    vertex_part = joint_part[weights.argmax(1)].astype(np.int16)

    reg = anny.KeypointsRegressor.coco(model)
    reg_w = reg.regression_weights.cpu().numpy()
    coco = np.stack([reg_w[reg.labels.index(_ANNY_COCO_LABEL[name])] for name in COCO17])
    faces = model.faces.cpu().numpy()
    if faces.shape[1] != 3:
        faces = model.get_triangular_faces().cpu().numpy()
    return _RigTables(
        faces=faces.astype(np.int32),
        segment_weights=weights.astype(np.float32),
        vertex_part=vertex_part,
        pivot_bone=np.array([labels.index(ANNY_PIVOT_BONE[j]) for j in
                             sorted(ANNY_PIVOT_BONE, key=SJ.get)]),
        hand_tip_bone={j: labels.index(b) for j, b in _HAND_TIP_BONE.items()},
        coco_regressor=coco.astype(np.float32),
        phenotype_labels=tuple(model.phenotype_labels),
    )


def _calibration():
    """anny's WHO-calibrated age mapping and conditional height Beta distributions."""
    import torch
    from anny.paths import get_anny_root_dir

    out = {}
    for gender in ("boys", "girls"):
        d = torch.load(get_anny_root_dir() / "data" / "shape_calibration" / f"{gender}.pth",
                       weights_only=True, map_location="cpu")
        out[gender] = {k: {kk: vv.numpy() for kk, vv in v.items()} for k, v in d.items()}
    return out


_CALIBRATION = None


def _years_to_anny_age(years: np.ndarray) -> np.ndarray:
    global _CALIBRATION
    _CALIBRATION = _CALIBRATION or _calibration()
    m = _CALIBRATION["boys"]["morphological_age_mapping"]
    return np.interp(years, m["morphological_age_anchors"], m["anny_age_anchors"])


def _height_beta(age: float, female: bool) -> tuple[float, float]:
    d = _CALIBRATION["girls" if female else "boys"]["conditional_height_distribution"]
    return (float(np.interp(age, d["age_anchors"], d["alpha_anchors"])),
            float(np.interp(age, d["age_anchors"], d["beta_anchors"])))


def _hsv_to_rgb(h, s, v):
    import colorsys

    return np.array(colorsys.hsv_to_rgb(h, s, v))


def sample_phenotypes(cfg: AvatarConfig, n: int, seed: int) -> Phenotypes:
    """N avatars' phenotypes and colours, reproducible from (cfg, seed) alone."""
    if n < 0:
        raise ValueError(f"n: must be >= 0, got {n}")
    labels = _rig_tables().phenotype_labels
    rng = rng_for(seed, "avatar_phenotypes")
    params = np.zeros((n, len(labels)))
    years = np.zeros(n)
    females = np.zeros(n, dtype=bool)
    shirts, trousers, skins, shoes = (np.zeros((n, 3)) for _ in range(4))
    # Shirt hues spread around the colour wheel from a random start so people differ in images.
    hue0 = rng.uniform()
    for i in range(n):
        child = rng.uniform() < cfg.child_fraction
        lo, hi = cfg.child_age_years if child else cfg.adult_age_years
        years[i] = rng.uniform(lo, hi)
        female = bool(rng.uniform() < cfg.female_fraction)
        females[i] = female
        age = float(_years_to_anny_age(np.array([years[i]]))[0])
        a, b = _height_beta(age, female)
        mean = a / (a + b)
        height = mean + cfg.height_variety * (rng.beta(a, b) - mean)
        values = {
            "gender": rng.uniform(0.85, 1.0) if female else rng.uniform(0.0, 0.15),
            "age": age,
            "muscle": rng.uniform(*cfg.muscle_range),
            "weight": rng.uniform(*cfg.weight_range),
            "height": float(np.clip(height, 0.0, 1.0)),
            "proportions": rng.uniform(*cfg.proportions_range),
        }
        params[i] = [values.get(label, 0.5) for label in labels]
        shirts[i] = _hsv_to_rgb((hue0 + i * 0.618034) % 1.0, rng.uniform(0.55, 0.95),
                                rng.uniform(0.55, 0.95))
        trousers[i] = _hsv_to_rgb(rng.uniform(), rng.uniform(0.1, 0.6), rng.uniform(0.15, 0.55))
        skins[i] = np.array(cfg.skin_tones[rng.integers(len(cfg.skin_tones))])
        shoes[i] = np.full(3, rng.uniform(0.05, 0.9))
    return Phenotypes(params=params, labels=labels, age_years=years, female=females, shirt=shirts,
                      trousers=trousers, skin=skins, shoes=shoes)


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector a to unit vector b."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    s = np.linalg.norm(v)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * ((1 - c) / s ** 2)


class _single_thread:
    """Run torch ops on one intra-op thread, restoring the caller's setting afterwards."""

    def __init__(self, torch):
        self.torch = torch

    def __enter__(self):
        self.saved = self.torch.get_num_threads()
        if self.saved != 1:
            self.torch.set_num_threads(1)

    def __exit__(self, *exc):
        if self.saved != 1:
            self.torch.set_num_threads(self.saved)


class AvatarSet:
    """N anny bodies with their rest shapes precomputed, posed in batches.

    `pose(rotations, pelvis)` takes per person the world rotation of each SMPL joint's segment in
    SMPL's convention (it maps SMPL canonical body-frame directions to world directions; the zero
    pose of a body standing upright facing +x is `sim.motion.retarget.UPRIGHT_FACING_X` for every
    joint) and the world position of the pelvis pivot.
    """

    def __init__(self, phenotypes: Phenotypes):
        import torch

        tables = _rig_tables()
        self.phenotypes = phenotypes
        self.faces = tables.faces
        self.vertex_part = tables.vertex_part
        self.segment_weights = tables.segment_weights
        self._coco = tables.coco_regressor
        n = len(phenotypes)
        model = load_anny_model()
        if n:
            with torch.no_grad():
                out = model(phenotype_kwargs=torch.as_tensor(phenotypes.params,
                                                              dtype=model.dtype))
            verts = out["rest_vertices"].cpu().numpy()
            heads = out["rest_bone_heads"].cpu().numpy()
        else:
            verts = np.zeros((0, len(tables.vertex_part), 3))
            heads = np.zeros((0, len(model.bone_labels), 3))
        verts, heads = self._to_rest_frame(verts, heads)
        self.rest_vertices = verts.astype(np.float32)               # (N, V, 3) anny A-pose
        self._rest_tt = torch.from_numpy(
            np.ascontiguousarray(self.rest_vertices.transpose(0, 2, 1)))   # (N, 3, V)
        self._segment_weights_tt = torch.from_numpy(
            np.ascontiguousarray(self.segment_weights.T))                  # (22, V)
        self._coco_tt = torch.from_numpy(np.ascontiguousarray(self._coco))  # (17, V)
        self.rest_pivots = heads[:, tables.pivot_bone]              # (N, 22, 3)
        self.tpose = np.stack([self._tpose_rotations(heads[i], tables) for i in range(n)]) \
            if n else np.zeros((0, NUM_JOINTS, 3, 3))
        self.rest_offsets = self._pivot_offsets(self.rest_pivots)   # (N, 22, 3) h_j - h_parent
        self.nose_weights = self._coco[COCO17.index("nose")]
        # Standing pelvis height of the T-posed body (soles on z = 0).
        from sim.motion.retarget import UPRIGHT_FACING_X

        if n:
            rot = np.broadcast_to(UPRIGHT_FACING_X, (n, NUM_JOINTS, 3, 3))
            posed = self.pose(rot, np.zeros((n, 3)))
            self.pelvis_height = -posed.vertices[:, :, 2].min(axis=1).astype(np.float64)
            # Standing heights of the ankle / ball pivots above the soles (for ground contact).
            feet = [SJ["l_ankle"], SJ["r_ankle"], SJ["l_foot"], SJ["r_foot"]]
            self.foot_clearance = posed.pivots[:, feet, 2].astype(np.float64) + \
                self.pelvis_height[:, None]
            self.leg_length = np.linalg.norm(self.rest_offsets[:, SJ["l_knee"]], axis=1) + \
                np.linalg.norm(self.rest_offsets[:, SJ["l_ankle"]], axis=1)
        else:
            self.pelvis_height = np.zeros(0)
            self.foot_clearance = np.zeros((0, 4))
            self.leg_length = np.zeros(0)

    def __len__(self):
        return len(self.rest_vertices)

    @property
    def num_vertices(self) -> int:
        return self.rest_vertices.shape[1]

    @staticmethod
    def _to_rest_frame(verts: np.ndarray, heads: np.ndarray):
        """anny native frame -> avatar rest frame: soles on z = 0, pelvis above the origin.
        Axes are unchanged (anny is already z up, metres, facing -y)."""
        root = heads[:, :1, :].copy()
        shift = np.concatenate([-root[..., :2], -verts[:, :, 2:].min(axis=1, keepdims=True)],
                               axis=-1)
        return verts + shift, heads + shift

    @staticmethod
    def _pivot_offsets(pivots: np.ndarray) -> np.ndarray:
        offsets = pivots.copy()
        parents = np.array(SMPL_PARENTS[1:])
        offsets[:, 1:] = pivots[:, 1:] - pivots[:, parents]
        return offsets

    @staticmethod
    def _tpose_rotations(heads: np.ndarray, tables: _RigTables) -> np.ndarray:
        """World-aligned rotation of each segment from anny's rest to the SMPL T-pose."""
        from sim.motion.joints import SMPL_JOINTS

        piv = heads[tables.pivot_bone]
        rot = np.zeros((NUM_JOINTS, 3, 3))
        for j, name in enumerate(SMPL_JOINTS):
            parent = SMPL_PARENTS[j]
            base = np.eye(3) if parent < 0 else rot[parent]
            if name in _TPOSE_DIRECTION:
                if name in _SEGMENT_CHILD:
                    tip = piv[SJ[_SEGMENT_CHILD[name]]]
                else:
                    tip = heads[tables.hand_tip_bone[name]]
                d = tip - piv[j]
                d = base @ (d / np.linalg.norm(d))
                rot[j] = _min_rotation(d, np.asarray(_TPOSE_DIRECTION[name], float)) @ base
            else:
                rot[j] = base
        return rot

    def vertex_colors(self) -> np.ndarray:
        """(N, V, 3) float32 per-vertex RGB: shirt, trousers, shoes, skin elsewhere."""
        ph = self.phenotypes
        part = self.vertex_part
        out = np.repeat(ph.skin[:, None, :], len(part), axis=1)
        for names, colors in ((_SHIRT_PARTS, ph.shirt), (_TROUSER_PARTS, ph.trousers),
                              (_SHOE_PARTS, ph.shoes)):
            mask = np.isin(part, [PART_NAMES.index(p) for p in names])
            out[:, mask] = colors[:, None, :]
        return out.astype(np.float32)

    def _forward_kinematics(self, rotations, pelvis, idx):
        """Segment rotations in the anny rest frame and world pivot positions (P, 22, 3)."""
        # T-pose correction first, then anny -> SMPL axes, then the SMPL world rotation.
        seg_rot = rotations @ SMPL_TO_ANNY.T @ self.tpose[idx]          # (P, 22, 3, 3)
        offsets = self.rest_offsets[idx]
        pos = np.empty((len(idx), NUM_JOINTS, 3))
        pos[:, 0] = pelvis
        for j in range(1, NUM_JOINTS):
            p = SMPL_PARENTS[j]
            pos[:, j] = pos[:, p] + np.einsum("pij,pj->pi", seg_rot[:, p], offsets[:, j])
        return seg_rot, pos

    def pivots(self, rotations: np.ndarray, pelvis: np.ndarray,
               indices: np.ndarray | None = None) -> np.ndarray:
        """World positions (P, 22, 3) of the SMPL joint pivots only (no skinning)."""
        idx, rotations, pelvis = self._check_pose_args(rotations, pelvis, indices)
        return self._forward_kinematics(rotations, pelvis, idx)[1]

    def ground_gap(self, pivots: np.ndarray, indices: np.ndarray | None = None) -> np.ndarray:
        """(P,) height of the lowest foot point above z = 0, estimated from the ankle and ball
        pivots against their standing heights (0 when a foot is flat on the ground)."""
        idx = np.arange(len(self)) if indices is None else np.asarray(indices)
        feet = [SJ["l_ankle"], SJ["r_ankle"], SJ["l_foot"], SJ["r_foot"]]
        return (pivots[:, feet, 2] - self.foot_clearance[idx]).min(axis=1)

    def _check_pose_args(self, rotations, pelvis, indices):
        idx = np.arange(len(self)) if indices is None else np.asarray(indices)
        rotations = np.asarray(rotations, dtype=np.float64)
        pelvis = np.asarray(pelvis, dtype=np.float64)
        P = len(idx)
        if rotations.shape != (P, NUM_JOINTS, 3, 3) or pelvis.shape != (P, 3):
            raise ValueError(f"pose: expected rotations ({P}, 22, 3, 3) and pelvis ({P}, 3), "
                             f"got {rotations.shape} and {pelvis.shape}")
        return idx, rotations, pelvis

    def pose(self, rotations: np.ndarray, pelvis: np.ndarray,
             indices: np.ndarray | None = None) -> PosedBodies:
        """Pose avatars `indices` (default all): rotations (P, 22, 3, 3), pelvis (P, 3)."""
        idx, rotations, pelvis = self._check_pose_args(rotations, pelvis, indices)
        P = len(idx)
        seg_rot, pos = self._forward_kinematics(rotations, pelvis, idx)
        trans = pos - np.einsum("pjik,pjk->pji", seg_rot, self.rest_pivots[idx])
        # One GEMM for everyone: (P*12, 22) x (22, V), coordinate-major so the rest is cheap
        # elementwise work on contiguous (P, 3, V) arrays. Done in torch on one thread: a
        # multi-threaded BLAS call this small is 10x slower when the cores are shared with
        # other work (parallel shard workers, sensors).
        import torch

        A = np.concatenate([seg_rot, trans[..., None]], axis=-1)            # (P, 22, 3, 4)
        A = A.transpose(0, 3, 2, 1).reshape(P * 12, NUM_JOINTS).astype(np.float32)
        with _single_thread(torch):
            B = (torch.from_numpy(A) @ self._segment_weights_tt).view(P, 4, 3, self.num_vertices)
            rest = self._rest_tt[torch.from_numpy(np.ascontiguousarray(idx))]   # (P, 3, V)
            vt = torch.addcmul(B[:, 3], B[:, 0], rest[:, 0:1])
            vt.addcmul_(B[:, 1], rest[:, 1:2]).addcmul_(B[:, 2], rest[:, 2:3])
            coco = (vt @ self._coco_tt.T).transpose(1, 2).numpy()              # (P, 17, 3)
            verts = vt.transpose(1, 2).contiguous().numpy()                   # (P, V, 3)
        pivots = pos.astype(np.float32)
        j15 = np.empty((P, len(JOINTS15), 3), dtype=np.float32)
        for k, name in enumerate(JOINTS15):
            if name == "nose":
                j15[:, k] = coco[:, COCO17.index("nose")]
            elif name == "mid_hip":
                j15[:, k] = (pivots[:, SJ["l_hip"]] + pivots[:, SJ["r_hip"]]) / 2
            elif name != "neck":
                j15[:, k] = pivots[:, SJ[_J15_FROM_PIVOT[name]]]
        j15[:, J15["neck"]] = neck_from_shoulders(j15)
        return PosedBodies(vertices=verts.astype(np.float32, copy=False), joints15=j15,
                           coco17=coco.astype(np.float32), pivots=pivots)


def build_avatars(cfg: AvatarConfig, n: int, seed: int) -> AvatarSet:
    """Sample N avatars from the config and precompute their rest shapes."""
    return AvatarSet(sample_phenotypes(cfg, n, seed))


__all__ = ["AvatarConfig", "Phenotypes", "PosedBodies", "AvatarSet", "PART_NAMES",
           "SMPL_TO_ANNY", "ANNY_PIVOT_BONE", "sample_phenotypes", "build_avatars",
           "load_anny_model", "anny_cache_dir"]

