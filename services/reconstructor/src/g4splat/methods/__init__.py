"""The methods: which stages each one runs and the config changes it makes (`registry`), and
the one entry point of a reconstruction job (`reconstruct`), shared by `g4splat run`, the
worker and the benchmarks."""
