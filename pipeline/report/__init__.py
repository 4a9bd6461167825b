"""The study report: tables in the paper's layout with the paper's numbers beside ours, and the
figures (PR curves, per-joint errors, entropy analysis, adaptation curves, rig layouts, skeleton
overlays), rendered as reports/study.md and a self-contained reports/study.html.

    python -m pipeline.report --params params.yaml --out reports

See pipeline/report/study.py and docs/report.md."""
