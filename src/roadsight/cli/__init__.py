"""Command line: one module per command group; parse, call the package API, print."""
