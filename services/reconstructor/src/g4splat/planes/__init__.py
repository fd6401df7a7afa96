"""G4Splat's plane modelling: per-view plane masks, global 3D planes, RANSAC fits and
plane-aware depth (Ni et al., ICLR 2026, Sec. 3.1); stage `planes`, method `pm`."""
