"""The 2D pose estimator interface and its BlazePose implementation (LiteRT, CPU).

    est = BlazePoseEstimator()                       # the pinned model file (pipeline.pose2d.model)
    pose = est.estimate(image, crop, keep_fn=None)   # -> Pose2D: keypoints (15, 3) [u, v, score]

Any estimator with `name` and `estimate(image (H, W, 3) uint8 RGB, crop, keep_fn) -> Pose2D` fits
the rest of pipeline.pose2d. Keypoints are full-image pixels (pixel centres at integers) in the
project's 15-joint layout (sim.skeleton.JOINTS15, "l_" = the person's left).

BlazePose facts this code relies on (measured on the pinned `full` model): input [1, 256, 256, 3]
float32 RGB in [0, 1] (other scalings break it); the five outputs are named Identity..Identity_4
in no fixed order, so they are told apart by shape: (1, 195) = 39 landmarks x (x, y, z,
visibility logit, presence logit) in crop pixels, (1, 1) pose flag (a probability), and heatmaps,
segmentation and world landmarks (unused). Landmarks 33 (hip centre) and 34 (body radius point)
define a second, upright crop (`crop_from_alignment`); the second pass is markedly more accurate
than the first (2.5 vs 4.5 px on the real example). BlazePose's "left" is the person's left.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from pipeline.pose2d.crops import Crop, crop_from_alignment, sample_crop
from pipeline.pose2d.model import model_path
from sim.skeleton import JOINTS15, NECK_FROM15

NUM_JOINTS = 15
# BlazePose landmark index per project joint; neck and mid_hip are midpoints of the pairs.
BLAZEPOSE_TO_15 = {"nose": 0, "l_shoulder": 11, "l_elbow": 13, "l_wrist": 15, "l_hip": 23, "l_knee": 25,
                   "l_ankle": 27, "r_shoulder": 12, "r_elbow": 14, "r_wrist": 16, "r_hip": 24, "r_knee": 26,
                   "r_ankle": 28}
# neck: the project's definition, the midpoint of our two shoulders (sim.skeleton.NECK_FROM15)
BLAZEPOSE_MIDPOINTS = {"neck": (BLAZEPOSE_TO_15[JOINTS15[NECK_FROM15[0]]], BLAZEPOSE_TO_15[JOINTS15[NECK_FROM15[1]]]),
                       "mid_hip": (23, 24)}
HIP_CENTER, BODY_RADIUS = 33, 34


@dataclass
class Pose2D:
    keypoints: np.ndarray                 # (15, 3) [u, v, score], image pixels
    flag: float                           # the estimator's "a person is in the crop" probability
    crop: Crop                            # the crop the keypoints were read from (last pass)
    extra: dict = field(default_factory=dict)


class Pose2DEstimator(Protocol):
    name: str

    def estimate(self, image: np.ndarray, crop: Crop,
                 keep_fn: Callable[[np.ndarray], np.ndarray] | None = None) -> Pose2D: ...


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.asarray(x, dtype=np.float64)))


def landmarks_to_15(lm: np.ndarray) -> np.ndarray:
    """BlazePose landmarks (>= 33, 3) [u, v, score] -> the project's 15 joints (15, 3).

    A midpoint joint's score is the smaller of its two landmarks' scores."""
    from sim.skeleton import JOINTS15

    out = np.zeros((NUM_JOINTS, 3))
    for j, name in enumerate(JOINTS15):
        if name in BLAZEPOSE_MIDPOINTS:
            a, b = BLAZEPOSE_MIDPOINTS[name]
            out[j, :2] = (lm[a, :2] + lm[b, :2]) / 2
            out[j, 2] = min(lm[a, 2], lm[b, 2])
        else:
            out[j] = lm[BLAZEPOSE_TO_15[name]]
    return out


class BlazePoseEstimator:
    """BlazePose landmark model through LiteRT, `passes` crops per estimate (the first from the
    caller's crop, each next one from the previous pass's landmarks 33/34)."""

    name = "blazepose_full"
    INPUT = 256

    def __init__(self, model=None, num_threads: int = 2, passes: int = 2):
        from ai_edge_litert.interpreter import Interpreter

        if passes < 1:
            raise ValueError(f"passes: must be at least 1, got {passes}")
        self.model_file = model_path(model)
        self.passes = passes
        self._it = Interpreter(model_path=str(self.model_file), num_threads=int(num_threads))
        self._it.allocate_tensors()
        inp = self._it.get_input_details()[0]
        if tuple(inp["shape"]) != (1, self.INPUT, self.INPUT, 3):
            raise ValueError(f"{self.model_file}: input shape {tuple(inp['shape'])}, expected (1, 256, 256, 3)")
        self._in = inp["index"]
        by_shape = {tuple(o["shape"]): o["index"] for o in self._it.get_output_details()}
        try:
            self._landmarks, self._flag = by_shape[(1, 195)], by_shape[(1, 1)]
        except KeyError:
            raise ValueError(f"{self.model_file}: no (1, 195) landmark / (1, 1) flag outputs "
                             f"(outputs: {sorted(by_shape)})") from None

    def run_crop(self, image: np.ndarray, crop: Crop, keep_fn=None) -> tuple[np.ndarray, float]:
        """One pass: landmarks (39, 5) [u, v, z, visibility, presence] in image pixels (scores
        as probabilities) and the pose flag."""
        x = sample_crop(image, crop, self.INPUT, keep_fn)
        self._it.set_tensor(self._in, x[None])
        self._it.invoke()
        raw = self._it.get_tensor(self._landmarks).reshape(39, 5).astype(np.float64)
        flag = float(self._it.get_tensor(self._flag).reshape(-1)[0])
        out = raw.copy()
        out[:, :2] = crop.to_image(raw[:, :2] / self.INPUT)
        out[:, 2] = raw[:, 2] / self.INPUT * crop.size     # depth, image-pixel units
        out[:, 3:] = _sigmoid(raw[:, 3:])
        return out, flag

    def estimate(self, image: np.ndarray, crop: Crop, keep_fn=None) -> Pose2D:
        lm, flag = self.run_crop(image, crop, keep_fn)
        for _ in range(self.passes - 1):
            nxt = crop_from_alignment(lm[HIP_CENTER, :2], lm[BODY_RADIUS, :2])
            if not np.isfinite(nxt.size) or nxt.size < 8:  # degenerate landmarks: keep this pass
                break
            crop = nxt
            lm, flag = self.run_crop(image, crop, keep_fn)
        # A joint's score: the model's probability that the landmark is visible (not occluded),
        # the closest analogue of a heatmap peak (ViTPose, the LiCamPose data's scores).
        kp = landmarks_to_15(np.column_stack([lm[:, :2], lm[:, 3]]))
        return Pose2D(keypoints=kp, flag=flag, crop=crop, extra={"landmarks": lm})
