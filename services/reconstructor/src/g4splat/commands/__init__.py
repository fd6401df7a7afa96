"""CLI subcommands, one module each, discovered by `g4splat.cli`."""
