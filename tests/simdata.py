"""A tiny simulated dataset shared by the simulator tests (built once per test session)."""
from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from sim.app import CONF_DIR, compose_config

# panoptic rig (5 x Mid-40), 2 people, 4 frames in 2 shards, small images
TINY = ["rig=panoptic", "rig.num_people=2", "frames=4", "output.shard_frames=2", "output.progress=false",
        "render.scale=0.1", "lidar.integration_s=0.05"]


def tiny_config(*extra):
    return compose_config(TINY + list(extra))


def compose_raw(*overrides):
    with initialize_config_dir(CONF_DIR, version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    from sim.generate import generate_dataset

    out = tmp_path_factory.mktemp("sim") / "tiny"
    return generate_dataset(tiny_config(), out=out)
