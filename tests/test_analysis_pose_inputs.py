import pytest

from pipeline.analysis.pose_inputs import run
from sim.stage import apply_sets
from sim.errors import UserError


def test_set_replaces_nested_pose_keys_and_rejects_bad_ones(tmp_path):
    pose = {"cube": {"grid": 32}, "width": 16}
    new = apply_sets(pose, "pose", ["cube.sigma_m=0.08", "width=8"])
    assert new == {"cube": {"grid": 32, "sigma_m": 0.08}, "width": 8}
    assert pose == {"cube": {"grid": 32}, "width": 16}   # the section itself is left as it was
    with pytest.raises(UserError, match="pose.width is not a section"):
        apply_sets(new, "pose", ["width.x=1"])
    (tmp_path / "p.yaml").write_text("pose: {}\n")
    with pytest.raises(UserError, match="expected key=value"):
        run(str(tmp_path / "p.yaml"), "n", ["cube.sigma_m"], ["a"], ["b"], ["fused"], str(tmp_path))
    with pytest.raises(UserError, match="params file not found"):
        run(str(tmp_path / "none.yaml"), "n", [], ["a"], ["b"], ["fused"], str(tmp_path))
