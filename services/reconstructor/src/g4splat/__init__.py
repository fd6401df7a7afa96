"""G4Splat reconstruction: geometry-guided 2D Gaussian splatting with a generative prior."""

__version__ = "0.1.0"
