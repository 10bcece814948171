"""Moved to :mod:`harness.store.field_formats` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.store.field_formats")
