"""Tools behind CLI sub-commands: bench, the paper report, plots and run metrics (imported by the CLI only)."""
