"""A raycaster of two layers: static meshes (ground, props) built once, dynamic meshes (people)
rebuilt every frame. The static layer's BVH is not rebuilt per frame, and large static triangles
(a 40 m ground plane) no longer slow the per-frame build of the people (measured in
docs/benchmarks.md). It offers the `Raycaster` interface, with mesh ids numbered dynamic first
(0..P-1), then static, so callers see one scene."""
from __future__ import annotations

import numpy as np

from sim.raycast import RayHits, make_raycaster


class LayeredRaycaster:
    name = "layered"

    def __init__(self, backend: str = "open3d", **kwargs):
        self.static = make_raycaster(backend, **kwargs)
        self.dynamic = make_raycaster(backend, **kwargs)
        self.static_key = None
        self.num_static = 0
        self.num_dynamic = 0

    @property
    def num_meshes(self) -> int:
        return self.num_dynamic + self.num_static

    def set_static(self, meshes, key=None) -> None:
        """Build the static layer, unless `key` equals the key it was last built with."""
        if key is not None and key == self.static_key:
            return
        self.static.build(list(meshes))
        self.num_static = len(meshes)
        self.static_key = key

    def build(self, meshes) -> "LayeredRaycaster":
        """(Re)build the dynamic layer."""
        self.dynamic.build(list(meshes))
        self.num_dynamic = len(meshes)
        if self.static_key is None and not self.static._built:
            self.set_static([])
        return self

    def _merge(self, a: RayHits, b: RayHits) -> RayHits:
        take_b = b.t < a.t
        mesh_b = np.where(b.mesh_id >= 0, b.mesh_id + self.num_dynamic, -1).astype(np.int32)
        return RayHits(t=np.where(take_b, b.t, a.t), mesh_id=np.where(take_b, mesh_b, a.mesh_id),
                       prim_id=np.where(take_b, b.prim_id, a.prim_id),
                       normal=np.where(take_b[:, None], b.normal, a.normal))

    def cast(self, origins, dirs) -> RayHits:
        return self._merge(self.dynamic.cast(origins, dirs), self.static.cast(origins, dirs))

    def cast_rays6(self, rays) -> RayHits:
        return self._merge(self.dynamic.cast_rays6(rays), self.static.cast_rays6(rays))
