"""Command-line tools; each module registers one ``tyre-ros`` subcommand."""
