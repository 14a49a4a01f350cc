"""Subcommands of the `ftismc` CLI, one module each (see ftismc_drake/cli.py)."""
