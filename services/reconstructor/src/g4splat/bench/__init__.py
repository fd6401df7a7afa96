"""Benchmarks (`g4splat bench NAME`), one module each with `register(subparsers)`.

Every benchmark prints one JSON document to stdout; progress goes to stderr.
"""
