"""Checkpoints are written atomically and byte-for-byte the same for the same content, also from
different processes: DVC hashes the files, so other bytes for the same weights would make every
stage downstream of a retrained one rerun."""
import hashlib
import subprocess
import sys
import textwrap


def test_same_content_same_bytes_across_processes(tmp_path):
    script = textwrap.dedent("""
        import sys, torch
        from pipeline.checkpoints import save_checkpoint_file, load_checkpoint_file
        torch.manual_seed(0)
        obj = {"model": {"w": torch.randn(4, 3)}, "epoch": 2, "cfg": {"grid": 16}}
        save_checkpoint_file(obj, sys.argv[1])
        back = load_checkpoint_file(sys.argv[1], "test", required=("model",))
        assert torch.equal(back["model"]["w"], obj["model"]["w"]) and back["epoch"] == 2
    """)
    paths = [tmp_path / "a" / "ck.pt", tmp_path / "b" / "ck.pt"]
    for p in paths:   # two processes: two process ids, which the temporary name holds
        subprocess.run([sys.executable, "-c", script, str(p)], check=True)
    digests = {hashlib.sha256(p.read_bytes()).hexdigest() for p in paths}
    assert len(digests) == 1
    assert not list(tmp_path.rglob("*.tmp"))   # no temporary file left behind
