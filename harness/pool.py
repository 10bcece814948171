"""Moved to :mod:`harness.suite.pool` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.suite.pool")
