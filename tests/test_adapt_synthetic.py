"""The self-contained synthetic rig-shift experiment (pipeline.adapt.synthetic) at toy size."""
import json

from pipeline.adapt.synthetic import main, source_rig, target_rig


def test_rigs_differ_in_views_lens_and_resolution():
    s, t = source_rig(), target_rig()
    assert len(s) == 4 and len(t) == 3
    assert not any(c.dist.any() for c in s) and all(c.dist[0] < 0 for c in t)
    assert (t[0].width, t[0].height) != (s[0].width, s[0].height)


def test_toy_run_writes_all_rows(tmp_path):
    main(["--out", str(tmp_path), "--persons", "6", "--test", "4", "--grid", "16", "--width", "4",
          "--pretrain-epochs", "1", "--epochs", "1", "--oracle"])
    r = json.loads((tmp_path / "adapt.json").read_text())
    assert set(r["target"]) == {"dlt", "direct", "adapted", "oracle"}
    assert all(v["mpjpe"] > 0 for v in r["target"].values())
    assert len(r["history"]) == 1 and "test_mpjpe" in r["history"][0]
    assert set(r["entropy"]) == {"direct", "adapted"}
