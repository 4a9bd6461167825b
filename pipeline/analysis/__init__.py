"""Diagnostics and reports that read the study's outputs (not DVC stage code)."""
