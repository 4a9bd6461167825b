"""Label-free validation of the adaptation: a view it never sees (docs/adapt.md, "Held-out views").

The adaptation's loss cannot say whether it helped: it falls on every rig, also where the 3D error
rises (on rigs with few views its minimum lies further from the truth than the pretrained network
already is). A view the adaptation never saw can: from a seeded fraction of the adaptation persons
seen in two or more views, one of those views (its camera and its 2D detections) is removed, so
neither the network's input nor the loss sees it; after every epoch (and before the first) the
bank's predictions of those persons, made from their other views, are projected into the removed
view and compared with its 2D detections. A 3D error (depth above all) shows there as a 2D one,
whatever the views kept say. `heldout_error` is the mean angular distance (pixels / focal length:
comparable across cameras of any resolution) with each joint's distance capped, so that the 2D
detector's gross errors (swapped or false detections) do not decide. `pipeline.adapt.loop.adapt`
keeps the weights of the epoch, or the pretrained ones, with the lowest held-out error
(`AdaptConfig.select`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from sim.geometry import Camera
from sim.labels import keypoints_seen
from sim.persons import PersonSample
from sim.rng import rng_for

# a view is held out only where it has this many detected joints (the association's default
# min_keypoints): fewer say too little, and the person keeps at least one other such view
HELDOUT_MIN_KEYPOINTS = 4


@dataclass
class HeldOutView:
    index: int           # the sample's index in the adaptation set
    camera: Camera       # the removed view's camera
    det2d: np.ndarray    # (K, 3) its 2D detections [u, v, score]


def hold_out_views(samples: Sequence[PersonSample], fraction: float, seed: int
                   ) -> tuple[list[PersonSample], list[HeldOutView]]:
    """(the samples, a seeded `fraction` of those with two or more views of at least
    HELDOUT_MIN_KEYPOINTS detected joints with one such view removed; the removed views). Seeded
    per sample (rng_for(seed, "adapt_heldout_view", frame, person)): the choice for a person does
    not depend on which other persons the set holds."""
    out, held = [], []
    for i, s in enumerate(samples):
        seen = keypoints_seen(s.det2d).sum(-1)                            # (V,)
        usable = np.flatnonzero(seen >= HELDOUT_MIN_KEYPOINTS)
        rng = rng_for(seed, "adapt_heldout_view", int(s.frame_index), int(s.person_id))
        draw, pick = float(rng.uniform()), int(rng.integers(1 << 30))
        if fraction > 0 and len(usable) >= 2 and draw < fraction:
            v = int(usable[pick % len(usable)])
            keep = [k for k in range(len(s.cameras)) if k != v]
            det = np.asarray(s.det2d)
            out.append(replace(s, cameras=[s.cameras[k] for k in keep], det2d=det[keep]))
            held.append(HeldOutView(i, s.cameras[v], np.asarray(det[v], np.float64)))
        else:
            out.append(s)
    return out, held


def heldout_error(joints: np.ndarray, held: Sequence[HeldOutView], cap: float) -> float | None:
    """Mean over the held-out views' detected joints of min(||project(X) - x|| / fx, cap) for the
    predictions `joints` (N, K, 3) of the whole adaptation set (indexed by HeldOutView.index);
    joints that project behind the camera or beyond its lens fold are left out. None without any."""
    errs = []
    for h in held:
        uv, _ = h.camera.project(np.asarray(joints[h.index], np.float64))
        ok = keypoints_seen(h.det2d) & np.isfinite(uv).all(-1)
        errs.append(np.linalg.norm(uv[ok] - h.det2d[ok, :2], axis=-1) / h.camera.K[0, 0])
    e = np.concatenate(errs) if errs else np.zeros(0)
    return float(np.minimum(e, cap).mean()) if len(e) else None
