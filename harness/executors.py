"""Moved to :mod:`harness.suite.executors` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.suite.executors")
