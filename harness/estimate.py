"""Moved to :mod:`harness.suite.estimate` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.suite.estimate")
