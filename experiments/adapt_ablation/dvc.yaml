# The adaptation's loss ablation (issue 10): not part of the default study (four more adaptations).
#   dvc repro experiments/adapt_ablation/dvc.yaml   (runs the default study's stages it needs first)
# ${paths.*}: the locations in the root params.yaml (DVC loads a params.yaml by default only beside
# dvc.yaml)
vars:
  - ../../params.yaml:paths
stages:
  adapt_ablation:
    wdir: ../..
    cmd: python -m pipeline.adapt.ablation --params params.yaml
    deps:
      - sim                       # the pipeline runs the simulator's geometry, dataset reader, configs
      - pipeline/__init__.py
      - pipeline/checkpoints.py
      - pipeline/cli.py
      - pipeline/detect
      - pipeline/metrics.py
      - pipeline/threads.py
      - pipeline/io/__init__.py
      - pipeline/io/clouds.py
      - pipeline/adapt
      - pipeline/pose
      - pipeline/baselines
      - ${paths.pose}
      - ${paths.detect}/pointpillars.pt
      - ${paths.sim}/target_adapt
      - ${paths.sim}/target_adapt_01
      - ${paths.sim}/target_adapt_02
      - ${paths.sim}/target_adapt_03
      - ${paths.sim}/target_adapt_04
      - ${paths.sim}/target_test
    params:
      - params.yaml:
          - pose
    outs:
      - ${paths.adapt}_ablation
    metrics:
      - ${paths.metrics}/adapt_ablation.json:
          cache: false
