# The adaptation's loss ablation (issue 10): not part of the default study (four more adaptations).
#   dvc repro experiments/adapt_ablation/dvc.yaml   (runs the default study's stages it needs first)
stages:
  adapt_ablation:
    wdir: ../..
    cmd: python -m pipeline.adapt.ablation --params params.yaml
    deps:
      - pipeline/adapt
      - pipeline/pose
      - data/pose
      - data/detect/pointpillars.pt
      - data/sim/target_adapt
      - data/sim/target_test
    params:
      - params.yaml:
          - pose
    outs:
      - data/adapt_ablation
    metrics:
      - metrics/adapt_ablation.json:
          cache: false
