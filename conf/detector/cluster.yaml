# @package detect
# Clustering baseline as the default method (same DetectorConfig; `cluster` holds its settings).
# Composed under `detect`, over the generated defaults (conf/defaults/detect.yaml).
method: cluster
