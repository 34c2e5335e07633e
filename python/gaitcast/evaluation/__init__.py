"""Evaluation: metrics, protocols and splits, the experiment grid with its result store, the local
and distributed runners, and the report (docs/evaluation.md)."""
