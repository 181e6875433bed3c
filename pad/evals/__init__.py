"""Evaluations that reproduce the dissertation's result tables (``pad eval ...``)."""
