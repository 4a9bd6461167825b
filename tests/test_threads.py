"""Training pins torch's thread count for its own work only (pipeline.threads)."""
import torch

from pipeline.threads import torch_threads


def test_thread_count_is_set_for_the_block_and_restored():
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with torch_threads(0):                       # 0: the caller's count
        assert torch.get_num_threads() == before
    try:
        with torch_threads(1):
            raise RuntimeError("interrupted")
    except RuntimeError:
        pass
    assert torch.get_num_threads() == before
