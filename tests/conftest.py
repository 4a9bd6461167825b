"""Shared pytest fixtures. Kept minimal: expensive shared resources only."""
import pytest

import sim  # noqa: F401  first: caps the CPU code paths before numpy loads (sim.numerics)


@pytest.fixture(scope="session")
def anny_model():
    """The one anny body model for the whole session (first build on a fresh machine takes
    1-2 minutes and fills anny's cache; later sessions load it in seconds)."""
    from sim.avatars import load_anny_model

    return load_anny_model()


@pytest.fixture
def one_thread():
    """Run a test with one torch thread (restored afterwards): stable timings, no oversubscription."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
