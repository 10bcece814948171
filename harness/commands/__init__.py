"""One module per ``hillbench`` subcommand."""
