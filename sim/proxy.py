"""Low-poly ray-casting proxies of the avatar meshes.

The scene's BVH must be rebuilt every frame (people move), and its build time grows with the
triangle count: ten 27,420-face anny bodies cost several times the whole per-frame budget. LiDAR
returns and occlusion tests therefore use a quadric-decimated proxy of the body (4,000 faces by
default; measured deviation from the full surface: mean 1.2 mm, 95th percentile 3.3 mm, max 8 mm),
while cameras render the full mesh.

The proxy is embedded in the full mesh: each proxy vertex is a fixed barycentric combination of one
full-mesh triangle's vertices. Because every anny body shares one topology, the same embedding
follows any avatar in any pose, at the cost of a gather and a weighted sum per frame.
"""
from __future__ import annotations

import numpy as np


class RaycastProxy:
    """A decimated surface that deforms with the full mesh (shared topology)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, vertex_part: np.ndarray,
                 target_faces: int = 4000):
        import open3d as o3d

        V = np.asarray(vertices, dtype=np.float64)
        F = np.asarray(faces, dtype=np.int64)
        full = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
        simple = full.simplify_quadric_decimation(int(target_faces))
        pv = np.asarray(simple.vertices, dtype=np.float32)
        self.faces = np.asarray(simple.triangles, dtype=np.int32)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
        closest = scene.compute_closest_points(o3d.core.Tensor(pv))
        prim = closest["primitive_ids"].numpy().astype(np.int64)
        uv = closest["primitive_uvs"].numpy().astype(np.float64)
        self.corner_vertices = F[prim]                                    # (V', 3) full-mesh vertex ids
        self.weights = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1).astype(np.float32)
        # the body part of a proxy face: the part of the full-mesh vertex its first corner sits on
        first = self.corner_vertices[self.faces[:, 0]]
        dominant = first[np.arange(len(first)), np.argmax(self.weights[self.faces[:, 0]], axis=1)]
        self.face_part = np.asarray(vertex_part, dtype=np.int16)[dominant]

    @property
    def num_faces(self) -> int:
        return len(self.faces)

    def vertices(self, full_vertices: np.ndarray) -> np.ndarray:
        """Proxy vertices (P, V', 3) of posed full meshes (P, V, 3)."""
        corners = full_vertices[:, self.corner_vertices]                  # (P, V', 3, 3)
        return np.einsum("pvkd,vk->pvd", corners, self.weights, optimize=True).astype(np.float32)
