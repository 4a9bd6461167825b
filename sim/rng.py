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
