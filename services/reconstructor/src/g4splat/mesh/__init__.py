"""Surface extraction: TSDF fusion or screened Poisson of rendered depth, component cleaning, a shaded preview."""
