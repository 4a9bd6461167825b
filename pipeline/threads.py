"""Torch's intra-op thread count for one block of work.

Why pinned at all: training is deterministic for a given thread count, not across counts (the
reductions are split differently), so the default study pins it (docs/benchmarks.md); and a
library call must not leave the caller's process with another count than it had."""
from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int):
    """Run the block with `n` torch threads (0: leave the count as it is); restored afterwards."""
    previous = torch.get_num_threads()
    if n:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(previous)
