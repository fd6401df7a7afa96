"""Surface extraction: TSDF fusion of rendered depth, component cleaning, a shaded preview."""
