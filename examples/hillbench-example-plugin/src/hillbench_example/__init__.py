"""An example hillbench plugin package (see docs/plugins.md in hillbench)."""
