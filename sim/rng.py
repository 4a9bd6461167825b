"""Seeded randomness: every random draw in the simulator comes from a Generator named by
(seed, purpose, *indices), so the same config and seed give identical output regardless of the
order in which frames, shards or sensors are processed (parallel workers, resumed runs)."""
from __future__ import annotations

import hashlib

import numpy as np


def _key(purpose: str) -> int:
    return int.from_bytes(hashlib.blake2b(purpose.encode(), digest_size=8).digest(), "little")


def rng_for(seed: int, purpose: str, *indices: int) -> np.random.Generator:
    """An independent, reproducible Generator for one purpose (e.g. 'lidar_noise', sensor, frame)."""
    entropy = [int(seed) & 0xFFFFFFFF, _key(purpose)] + [int(i) & 0xFFFFFFFF for i in indices]
    return np.random.default_rng(np.random.SeedSequence(entropy))


def normal_f32(rng: np.random.Generator, n: int, sigma: float = 1.0) -> np.ndarray:
    """`n` float32 draws from N(0, sigma^2) by the Box-Muller transform of rng's uniforms.

    The LiDAR return model draws one range error per point, every frame; NumPy's float32
    ziggurat (`standard_normal`) measured ~16 ns per draw on the project's 2-core VM and Box-Muller
    on two vectorised uniforms ~9 ns (`python -m sim.sensor_bench`). Exactly Gaussian, seeded
    like every other draw.
    """
    m = (int(n) + 1) // 2
    u = rng.random((2, m), dtype=np.float32)
    # 1 - u is in (0, 1]: the log never sees 0
    radius = np.sqrt(np.float32(-2.0) * np.log1p(-u[0]))
    radius *= np.float32(sigma)
    angle = u[1] * np.float32(2 * np.pi)
    out = np.empty(2 * m, dtype=np.float32)
    np.multiply(radius, np.cos(angle), out=out[:m])
    np.multiply(radius, np.sin(angle), out=out[m:])
    return out[:n]
