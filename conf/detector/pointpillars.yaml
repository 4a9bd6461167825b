# @package detect
# PointPillars person detector (pipeline.detect.config.DetectorConfig). Composed under `detect`,
# over the generated defaults (conf/defaults/detect.yaml: every key, from the dataclass); the
# study's own choices are in conf/config.yaml's `detect` section.
method: pointpillars
