"""Ray casting against triangle meshes: one interface, two backends.

The LiDAR simulator and the label writer (joint occlusion tests) cast rays through a `Raycaster`:

    caster = make_raycaster("open3d")          # or "embree"
    caster.build([(vertices, faces), ...])     # mesh id = position in this list
    hits = caster.cast(origins, dirs)          # RayHits, one entry per ray

`t` is the ray parameter of the first hit in units of |dir| (metres for unit directions), `inf` on a
miss; `mesh_id` is the index of the hit mesh in the list given to `build` (-1 on a miss); `prim_id`
the triangle index inside that mesh (-1 on a miss); `normal` the unit geometric normal of the hit
triangle, oriented by the triangle's winding (right-hand rule, v0->v1->v2), zeros on a miss.

Backends (see docs/sensors.md for the measured rates):
- "open3d": `open3d.t.geometry.RaycastingScene` (Embree 3 inside, multi-threaded cast). Default.
- "embree": embreex (Embree via Cython, the library behind trimesh's `ray_pyembree`), one geometry
  per mesh so Embree's geometry id is the mesh id; single-threaded per call.

Scenes change every frame (people move), so `build` is called per frame; its cost is reported by
`sim.sensor_bench`. Open3D builds its BVH lazily on the first query; `build` forces that so the
measured build time is the whole per-frame cost.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

MeshArrays = tuple[np.ndarray, np.ndarray]


@dataclass
class RayHits:
    """First hits of N rays (see the module docstring for the meaning of each field)."""

    t: np.ndarray        # (N,) float32, inf on miss
    mesh_id: np.ndarray  # (N,) int32, -1 on miss
    prim_id: np.ndarray  # (N,) int32, -1 on miss
    normal: np.ndarray   # (N, 3) float32, zeros on miss

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool mask of rays that hit something."""
        return self.mesh_id >= 0

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def points(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """(N, 3) hit points origin + t * dir (NaN rows on a miss)."""
        t = np.where(self.hit, self.t, np.nan).astype(np.float32)
        return np.asarray(origins, dtype=np.float32) + np.asarray(dirs, dtype=np.float32) * t[:, None]


def _check_meshes(meshes: Iterable[MeshArrays]) -> list[tuple[np.ndarray, np.ndarray]]:
    checked = []
    for i, mesh in enumerate(meshes):
        try:
            vertices, faces = mesh
        except (TypeError, ValueError):
            raise ValueError(f"meshes[{i}]: expected a (vertices, faces) pair") from None
        vertices = np.asarray(vertices, dtype=np.float32)
        faces = np.asarray(faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"meshes[{i}].vertices: expected shape (n, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"meshes[{i}].faces: expected shape (m, 3), got {faces.shape}")
        if not np.issubdtype(faces.dtype, np.integer):
            raise ValueError(f"meshes[{i}].faces: expected integer indices, got {faces.dtype}")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise ValueError(f"meshes[{i}].faces: index out of range for {len(vertices)} vertices")
        if not np.all(np.isfinite(vertices)):
            raise ValueError(f"meshes[{i}].vertices: contains NaN or inf")
        checked.append((np.ascontiguousarray(vertices), faces))
    return checked


def _check_rays(origins, dirs) -> tuple[np.ndarray, np.ndarray]:
    origins = np.asarray(origins, dtype=np.float32)
    dirs = np.asarray(dirs, dtype=np.float32)
    if origins.ndim == 1 and origins.shape == (3,):
        origins = np.broadcast_to(origins, dirs.shape)
    if dirs.ndim != 2 or dirs.shape[1] != 3:
        raise ValueError(f"dirs: expected shape (N, 3), got {dirs.shape}")
    if origins.shape != dirs.shape:
        raise ValueError(f"origins: shape {origins.shape} does not match dirs {dirs.shape}")
    return origins, dirs


def _miss_hits(n: int) -> RayHits:
    return RayHits(t=np.full(n, np.inf, dtype=np.float32), mesh_id=np.full(n, -1, dtype=np.int32),
                   prim_id=np.full(n, -1, dtype=np.int32), normal=np.zeros((n, 3), dtype=np.float32))


class Raycaster:
    """Interface shared by the backends. Subclasses implement `_build` and `_cast`."""

    name = "base"

    def __init__(self):
        self.num_meshes = 0
        self._built = False

    def build(self, meshes: Sequence[MeshArrays]) -> "Raycaster":
        """(Re)build the acceleration structure for `meshes`; mesh id = index in the list."""
        checked = _check_meshes(meshes)
        self.num_meshes = len(checked)
        self._build(checked)
        self._built = True
        return self

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> RayHits:
        """First hit of each ray origins[i] + t * dirs[i], t > 0. origins may be one (3,) point."""
        if not self._built:
            raise ValueError(f"{self.name}: cast() called before build()")
        origins, dirs = _check_rays(origins, dirs)
        if self.num_meshes == 0 or len(dirs) == 0:
            return _miss_hits(len(dirs))
        return self._cast(origins, dirs)

    def cast_rays6(self, rays: np.ndarray) -> RayHits:
        """Like `cast`, for a (N, 6) float32 array [origin, dir] (the LiDAR's hot path: no split)."""
        rays = np.asarray(rays, dtype=np.float32)
        if rays.ndim != 2 or rays.shape[1] != 6:
            raise ValueError(f"rays: expected shape (N, 6), got {rays.shape}")
        if not self._built:
            raise ValueError(f"{self.name}: cast() called before build()")
        if self.num_meshes == 0 or len(rays) == 0:
            return _miss_hits(len(rays))
        return self._cast6(rays)

    # backend hooks ------------------------------------------------------------------------------
    def _build(self, meshes):  # pragma: no cover - abstract
        raise NotImplementedError

    def _cast(self, origins, dirs) -> RayHits:
        return self._cast6(np.concatenate([origins, dirs], axis=1))

    def _cast6(self, rays) -> RayHits:
        return self._cast(rays[:, :3], rays[:, 3:])


class Open3DCaster(Raycaster):
    """Open3D `RaycastingScene` backend (multi-threaded; the default)."""

    name = "open3d"

    def __init__(self, nthreads: int = 0):
        super().__init__()
        import open3d as o3d  # imported here: Open3D is heavy and needs libgl1/libusb at import

        self._o3d = o3d
        self.nthreads = int(nthreads)
        self._scene = None
        self._geom_to_mesh = np.zeros(0, dtype=np.int32)

    def _build(self, meshes):
        o3d = self._o3d
        scene = o3d.t.geometry.RaycastingScene()
        geometry_ids = []
        for vertices, faces in meshes:
            geometry_ids.append(scene.add_triangles(
                o3d.core.Tensor.from_numpy(vertices),
                o3d.core.Tensor.from_numpy(np.ascontiguousarray(faces, dtype=np.uint32))))
        # geometry ids are assigned 0, 1, ... today; map them explicitly so that never matters
        lut = np.full(max(geometry_ids, default=-1) + 2, -1, dtype=np.int32)
        lut[np.asarray(geometry_ids, dtype=np.int64)] = np.arange(len(meshes), dtype=np.int32)
        self._geom_to_mesh = lut
        # the common case (ids 0..M-1): a zero-copy view maps ids, and INVALID_ID reads as -1
        self._ids_are_indices = geometry_ids == list(range(len(meshes)))
        self._scene = scene
        if meshes:
            # The BVH is committed lazily on the first query: pay it here, where it belongs.
            scene.cast_rays(o3d.core.Tensor(np.array([[0, 0, 0, 0, 0, 1]], dtype=np.float32)))

    def _cast6(self, rays) -> RayHits:
        o3d = self._o3d
        ans = self._scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)),
                                    nthreads=self.nthreads)
        t = ans["t_hit"].numpy()
        gid = ans["geometry_ids"].numpy()
        if self._ids_are_indices:
            mesh_id = gid.view(np.int32)
        else:
            miss = gid == self._scene.INVALID_ID
            gid = np.where(miss, len(self._geom_to_mesh) - 1, gid)  # last LUT entry is -1
            mesh_id = self._geom_to_mesh[gid]
        prim_id = ans["primitive_ids"].numpy().view(np.int32)  # INVALID_ID (2^32-1) reads as -1
        normal = ans["primitive_normals"].numpy()
        return RayHits(t=t, mesh_id=mesh_id, prim_id=prim_id, normal=normal)


class EmbreeCaster(Raycaster):
    """embreex backend (Embree through the package trimesh's `ray_pyembree` uses)."""

    name = "embree"

    def __init__(self):
        super().__init__()
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self._rtcore_scene = rtcore_scene
        self._triangle_mesh = TriangleMesh
        self._scene = None
        self._face_normals: list[np.ndarray] = []

    def _build(self, meshes):
        scene = self._rtcore_scene.EmbreeScene()
        self._keep = []  # embreex does not own the arrays: keep them alive with the scene
        normals = []
        for vertices, faces in meshes:
            faces32 = np.ascontiguousarray(faces, dtype=np.int32)
            self._triangle_mesh(scene=scene, vertices=vertices, indices=faces32)
            self._keep.append((vertices, faces32))
            # Embree's Ng is unnormalised and its sign convention is Embree's: compute our own
            # winding-oriented unit normals once per build, looked up per hit.
            tri = vertices[faces32]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            length = np.linalg.norm(n, axis=1, keepdims=True)
            normals.append((n / np.where(length > 0, length, 1.0)).astype(np.float32))
        self._scene = scene
        self._face_normals = normals
        offsets = np.cumsum([0] + [len(n) for n in normals])
        self._normal_offsets = offsets[:-1].astype(np.int64)
        self._all_normals = (np.concatenate(normals) if normals
                             else np.zeros((0, 3), dtype=np.float32))

    def _cast(self, origins, dirs) -> RayHits:
        res = self._scene.run(np.ascontiguousarray(origins), np.ascontiguousarray(dirs), output=1)
        mesh_id = res["geomID"].astype(np.int32)
        prim_id = res["primID"].astype(np.int32)
        hit = mesh_id >= 0
        t = np.where(hit, res["tfar"], np.inf).astype(np.float32)
        normal = np.zeros((len(t), 3), dtype=np.float32)
        if hit.any():
            flat = self._normal_offsets[mesh_id[hit]] + prim_id[hit]
            normal[hit] = self._all_normals[flat]
        prim_id = np.where(hit, prim_id, -1).astype(np.int32)
        return RayHits(t=t, mesh_id=mesh_id, prim_id=prim_id, normal=normal)


RAYCASTERS = {"open3d": Open3DCaster, "embree": EmbreeCaster}


def make_raycaster(name: str = "open3d", **kwargs) -> Raycaster:
    """A new, empty raycaster of backend `name` (a key of RAYCASTERS)."""
    if name not in RAYCASTERS:
        raise ValueError(f"raycaster: unknown backend {name!r}; choose one of {sorted(RAYCASTERS)}")
    return RAYCASTERS[name](**kwargs)


def segment_occluded(caster: Raycaster, origins: np.ndarray, targets: np.ndarray,
                     ignore_mesh_ids: Sequence[int] = (), own_mesh_id: np.ndarray | None = None,
                     tolerance: float = 0.02, max_passes: int = 4) -> np.ndarray:
    """(N,) bool: is the segment origins[i] -> targets[i] blocked by a mesh before the target?

    A segment is occluded when some surface lies on it closer than |target - origin| - tolerance
    and that surface belongs neither to `ignore_mesh_ids` (applied to every segment) nor to
    `own_mesh_id[i]` (one id per segment, -1 for none; e.g. the body a joint belongs to, since a
    joint lies inside its own body's surface). Hits on ignored meshes are stepped over by
    re-casting from just past them, up to `max_passes` casts in total.
    """
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise ValueError(f"targets: expected shape (N, 3), got {targets.shape}")
    origins = np.broadcast_to(np.asarray(origins, dtype=np.float64), targets.shape)
    if tolerance < 0:
        raise ValueError("tolerance: must be >= 0")
    n = len(targets)
    seg = targets - origins
    length = np.linalg.norm(seg, axis=1)
    dirs = seg / np.where(length > 0, length, 1.0)[:, None]
    own = (np.full(n, -1, dtype=np.int64) if own_mesh_id is None
           else np.broadcast_to(np.asarray(own_mesh_id, dtype=np.int64), (n,)))
    ignore = np.asarray(list(ignore_mesh_ids), dtype=np.int64)

    occluded = np.zeros(n, dtype=bool)
    active = np.flatnonzero(length > tolerance)
    start = np.zeros(n)  # distance along the segment already cleared
    for _ in range(max(1, int(max_passes))):
        if active.size == 0:
            break
        o = origins[active] + dirs[active] * start[active, None]
        hits = caster.cast(o, dirs[active])
        dist = start[active] + hits.t.astype(np.float64)
        before = hits.hit & (dist < length[active] - tolerance)
        allowed = (hits.mesh_id == own[active]) | np.isin(hits.mesh_id, ignore)
        occluded[active[before & ~allowed]] = True
        # rays stopped by an allowed surface before the target continue from just past it
        again = before & allowed
        # a step relative to the distance keeps float32 re-hits of the same triangle away
        start[active[again]] = dist[again] + np.maximum(1e-4, 1e-5 * dist[again])
        active = active[again]
    return occluded
