"""Does this machine compute the project's bytes? (sim.numerics)

    python -m sim.fingerprint          # digests of a tiny simulation and a seeded training step
    python -m sim.fingerprint --env    # the CPU caps as `export` lines, for scripts that load numpy first

Simulates a tiny dataset (panoptic rig, 2 people, 2 frames, no images) in a temporary directory
and runs one seeded forward and backward pass of a small 3D convolution network on 2 threads (the
operations of the pose networks, on the study's thread count), then compares the digests of the
tables and of the gradients with the reference digests committed below, the machine's on which
the study's committed data and metrics were computed. Prints one JSON line; exit status 1 when a
digest differs: then `dvc repro` on this machine will not give the committed figures bit for bit
(each run on it is still deterministic), and the line says which part differs and the caps in force.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

from sim.numerics import CAPS, cpu_has_avx2_fma

# Computed on the session-11 machine (AMD EPYC, AVX2 + FMA, caps in force), with the pinned
# package versions of pyproject.toml.
REFERENCE = {"simulation": "b1fb0004e6ee", "training_step": "97a88222b652"}

SIM_OVERRIDES = ["rig=panoptic", "rig.num_people=2", "frames=2", "render=none", "output.progress=false"]


def simulation_digest() -> str:
    from sim.app import compose_config
    from sim.generate import generate_dataset

    cfg = compose_config(SIM_OVERRIDES)
    with tempfile.TemporaryDirectory() as tmp:
        out = generate_dataset(cfg, out=Path(tmp) / "fingerprint")
        h = hashlib.md5()
        for p in sorted(out.rglob("*.parquet")):
            h.update(hashlib.md5(p.read_bytes()).hexdigest().encode() + b"  ./" +
                     str(p.relative_to(out)).encode() + b"\n")
    return h.hexdigest()[:12]


def training_step_digest(threads: int = 2) -> str:
    """On `threads` torch threads, as the default study pins (pose.torch_threads): the backward
    pass's reductions are split by thread, so its bytes depend on the count (measured)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return _training_step()
    finally:
        torch.set_num_threads(before)


def _training_step() -> str:
    import torch

    g = torch.Generator().manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv3d(2, 8, 3, padding=1), torch.nn.BatchNorm3d(8), torch.nn.ReLU(),
                              torch.nn.Conv3d(8, 4, 3, padding=1))
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.1)
    x = torch.randn(2, 2, 16, 16, 16, generator=g)
    y = net(x)
    (y.softmax(dim=1) * torch.linspace(0, 1, 4)[None, :, None, None, None]).sum().backward()
    h = hashlib.md5(y.detach().numpy().tobytes())
    for p in net.parameters():
        h.update(p.grad.numpy().tobytes())
    return h.hexdigest()[:12]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.fingerprint", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", action="store_true", help="print the CPU caps as export lines and stop")
    a = ap.parse_args(argv)
    if a.env:
        for k, v in CAPS.items():
            print(f"export {k}='{v}'")
        return 0
    return report({"simulation": simulation_digest(), "training_step": training_step_digest()}, REFERENCE)


def report(got: dict, reference: dict) -> int:
    """Print the digests against the reference (and this CPU's caps) as one JSON line; the exit
    status: 1 when any digest with a reference differs. Shared with pipeline.fingerprint."""
    import torch

    # a reference is one digest or the digests of every machine known to compute the committed bytes
    differs = [k for k, v in reference.items() if v is not None and got[k] not in ((v,) if isinstance(v, str) else v)]
    print(json.dumps({"digests": got, "reference": reference, "matches": not differs, "differs": differs,
                      "avx2_fma": cpu_has_avx2_fma(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                      "caps": {k: os.environ.get(k) for k in CAPS}}))
    return 1 if differs else 0


if __name__ == "__main__":
    sys.exit(main())
