"""Moved to :mod:`harness.report.stats` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.report.stats")
