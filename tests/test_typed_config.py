"""The one typed loader (sim.typed_config.build_dataclass) that every section goes through: the
simulator's, detect, pose and pose.adapt."""
from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from sim.typed_config import ConfigError, build_dataclass


@dataclass
class Inner:
    size: int = 2
    scale: float = 1.0

    def validate(self):
        if self.size < 1:
            raise ValueError(f"size: must be >= 1, got {self.size}")


@dataclass
class Outer:
    name: str = "a"
    paths: str | list = "data/x"
    ranges: tuple[float, float] = (0.0, 1.0)
    tags: list = field(default_factory=list)
    inner: Inner = field(default_factory=Inner)


@dataclass
class SelfChecked:
    """Checks its own types with a ConfigError naming the full key (as detect.background does)."""
    window: int = 3

    def validate(self):
        if not isinstance(self.window, int):
            raise ConfigError(f"sec.window: must be an integer, got {self.window!r}")


def test_nested_sections_lists_and_defaults():
    cfg = build_dataclass(Outer, {"inner": {"size": 4}, "ranges": [1, 2], "tags": ("x", "y"),
                                  "paths": ["a", "b"]}, "sec")
    assert cfg.inner == Inner(size=4, scale=1.0)
    assert cfg.ranges == (1.0, 2.0) and all(isinstance(v, float) for v in cfg.ranges)
    assert cfg.tags == ["x", "y"] and isinstance(cfg.tags, list)
    assert cfg.paths == ["a", "b"]
    assert build_dataclass(Outer, None, "sec") == Outer()
    assert build_dataclass(Outer, {"inner": None}, "sec").inner == Inner()


@pytest.mark.parametrize("data, message", [
    ({"inner": {"foo": 1}}, "sec.inner.foo: unknown key (known: scale, size)"),
    ({"bar": 1}, "sec.bar: unknown key (known: inner, name, paths, ranges, tags)"),
    ({"inner": {"size": 0}}, "sec.inner.size: must be >= 1, got 0"),
    ({"inner": {"size": "big"}}, "sec.inner.size: expected an integer, got 'big'"),
    ({"inner": 3}, "sec.inner: must be a mapping of Inner keys, got 3"),
    ({"ranges": [1, 2, 3]}, "sec.ranges: expected 2 values, got 3"),
    ({"paths": 5}, "sec.paths: expected a string or a list, got 5"),
    ({"inner": {"scale": float("nan")}}, "sec.inner.scale: must be finite"),
])
def test_problems_are_one_line_naming_the_dotted_key(data, message):
    with pytest.raises(ConfigError) as err:
        build_dataclass(Outer, data, "sec")
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_a_schema_that_names_its_own_keys_keeps_its_wording():
    with pytest.raises(ConfigError, match=r"^sec\.window: must be an integer, got 'ten'$"):
        build_dataclass(SelfChecked, {"window": "ten"}, "sec")


def test_pipeline_sections_share_the_loader():
    """detect, pose and pose.adapt name nested keys the same way and check types (a string for a
    number was a TypeError traceback before the sections shared the loader)."""
    from pipeline.adapt.stage import AdaptStageConfig
    from pipeline.detect.config import DetectorConfig
    from pipeline.pose.stage import PoseStageConfig

    cases = [
        (lambda: DetectorConfig.from_dict({"refiner": {"widht": 8}}), "detect.refiner.widht: unknown key (known: "),
        (lambda: DetectorConfig.from_dict({"lr": "fast"}), "detect.lr: expected a number, got 'fast'"),
        (lambda: PoseStageConfig.from_dict({"train": {"epochs": "x"}}), "pose.train.epochs: expected an integer"),
        (lambda: PoseStageConfig.from_dict({"cube": {"grid": 1}}), "pose.cube.grid: must be >= 2"),
        (lambda: AdaptStageConfig.from_dict({"association": {"foo": 1}}),
         "pose.adapt.association.foo: unknown key (known: max_anchors, max_cost, "),
        (lambda: AdaptStageConfig.from_dict({"epochs": "x"}), "pose.adapt.epochs: expected an integer, got 'x'"),
    ]
    for build, message in cases:
        with pytest.raises(ConfigError) as err:
            build()
        assert str(err.value).startswith(message), str(err.value)
    # the section-specific rules stay with the caller: pose ignores its `adapt` subsection,
    # train_data is one path or a list of them
    pose = PoseStageConfig.from_dict({"adapt": {"anything": 1}, "train_data": ["a", "b"]})
    assert pose.train_paths() == ["a", "b"] and PoseStageConfig.from_dict({"train_data": "a"}).train_paths() == ["a"]
    # ranges given as lists of ints come out as the float tuples the detector code expects
    assert DetectorConfig.from_dict({"x_range": [-4, 4]}).x_range == (-4.0, 4.0)
    assert DetectorConfig.from_dict(None) == DetectorConfig().validate()


def test_paths_section_moves_every_location_at_once():
    """conf/ writes each dataset / checkpoint / metrics location once (`paths`); one override moves
    it in every section, and the DVC pipelines name locations only through ${paths.*}."""
    import re
    from pathlib import Path

    import yaml

    from sim.params import compose_params

    moved = compose_params(["paths.sim=/x/sim", "paths.detect=/x/det", "paths.pose=/x/pose",
                            "paths.pose_panoptic=/x/pan", "paths.adapt=/x/adapt", "paths.metrics=/x/m",
                            "paths.sim_random=/x/rand", "paths.pose_random_rigs=/x/prr"])
    data = yaml.safe_load(moved)
    body = yaml.safe_dump({k: v for k, v in data.items() if k != "paths"})
    assert not re.search(r"(?<![\w/])(data/|metrics/)", body), "a location not written through paths"
    pose = data["pose"]
    assert pose["train_data"][0] == "/x/sim/train" and pose["detector_checkpoint"] == "/x/det/pointpillars.pt"
    assert pose["adapt"]["oracle_dir"] == "/x/pan" and pose["adapt"]["metrics"] == "/x/m/adapt.json"
    assert data["out"].startswith("/x/sim/") and data["pose_runs"]["random_rigs"]["train_data"][0] == "/x/rand/random_00"
    root = Path(__file__).resolve().parents[1]
    for dvc in [root / "dvc.yaml", *sorted((root / "experiments").glob("*/dvc.yaml"))]:
        literal = [line.strip() for line in dvc.read_text().splitlines() if not line.lstrip().startswith("#")
                   and re.search(r"(?<![\w/])(data|metrics)/", line)]
        assert not literal, (f"{dvc}: a location written out; add it to `paths` in conf/config.yaml and "
                             f"write ${{paths.NAME}} (docs/configs.md, Paths): {literal[:3]}")


def test_merge_keys_may_override_what_they_merge():
    import yaml

    from sim.typed_config import unique_key_loader

    text = ("a: {base: &base {x: 1}, mid: &mid {<<: *base, x: 2}}\n"
            "outer: {<<: *mid, y: 3}\nlist: [*base, {<<: [*base, *mid], x: 4}]\n")
    assert yaml.load(text, Loader=unique_key_loader()) == yaml.safe_load(text)


@pytest.mark.parametrize("text, message", [
    (None, "params file not found"),
    ("detect: [1\n", "cannot read parameters"),
    ("- a\n- b\n", "must be a YAML mapping of sections, got list"),
    ("pose:\n  epochs: 3\n  lr: 0.1\n  epochs: 5\n", "key 'epochs' given twice in one mapping (lines 2 and 4); keep one"),
    ("detect: {a: 1, a: 2}\n", "key 'a' given twice in one mapping (lines 1 and 1)"),
])
def test_every_stage_reads_params_through_one_reader(tmp_path, text, message):
    """sim.typed_config.read_params: the pose, adapt and detect stages report a bad params file the
    same way, one line naming it."""
    from pipeline.adapt.stage import load_configs
    from pipeline.detect.stage import load_params
    from pipeline.pose.stage import load_stage_config
    from sim.typed_config import read_params

    p = tmp_path / "params.yaml"
    if text is not None:
        p.write_text(text)
    from pipeline.detect.rigs import rig_splits

    for read in (read_params, load_params, load_stage_config, load_configs, lambda p: rig_splits(p, "detect_rig_splits")):
        with pytest.raises(ConfigError) as e:
            read(p)
        assert str(e.value).startswith(f"{p}: {message}") and "\n" not in str(e.value)


@pytest.mark.parametrize("section, key, value", [
    ("pose", "train_data", []), ("pose", "train_data", ["data/sim/train", ""]),
    ("pose.adapt", "target_data", []), ("pose.adapt", "target_data", ["data/a", 3]),
])
def test_a_path_list_field_names_its_key_when_it_holds_no_path(section, key, value):
    """pose.train_data and pose.adapt.target_data take one path or a list of paths (one reader,
    sim.typed_config.path_list); an empty list or a non-path is one line naming the key."""
    from pipeline.adapt.stage import AdaptStageConfig
    from pipeline.pose.stage import PoseStageConfig

    schema = {"pose": PoseStageConfig, "pose.adapt": AdaptStageConfig}[section]
    with pytest.raises(ConfigError, match=f"^{section}.{key}: must be a dataset path or a non-empty list"):
        schema.from_dict({key: value})
    paths = {"train_data": "train_paths", "target_data": "target_paths"}[key]
    assert getattr(schema.from_dict({key: "data/x"}), paths)() == ["data/x"]


def test_first_difference_names_the_setting_both_sides_have_first():
    """The one "trained / written with other settings" comparison (datasets, pose and detector
    checkpoints, adaptations): the dotted key of the first differing setting with both values, a
    key only one side records named after the keys both have, nested mappings followed."""
    from sim.typed_config import ABSENT, first_difference

    assert first_difference({"a": 1, "b": {"c": [1, 2]}}, {"a": 1, "b": {"c": [1, 2]}}) is None
    assert first_difference({"a": 1, "b": {"c": 2}}, {"a": 1, "b": {"c": 3}}) == ("b.c", 2, 3)
    # a changed schedule is named, not the epochs only the cosine schedule records
    old = {"train": {"lr_schedule": "cosine", "epochs": 4, "lr": 1e-3}}
    new = {"train": {"lr_schedule": "constant", "lr": 1e-3}}
    assert first_difference(old, new) == ("train.lr_schedule", "cosine", "constant")
    assert first_difference({"x": 1}, {"x": 1, "y": 2}, "pose.adapt.") == ("pose.adapt.y", ABSENT, 2)
    assert repr(ABSENT) == "(absent)"
    assert first_difference(None, {"a": 1}) == ("config", None, {"a": 1})
