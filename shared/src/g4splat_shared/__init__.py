"""Light code shared by the G4Splat services.

Importing this package (or any module in it) must not load torch, Open3D, pycolmap or
diffusers; `tests/shared/test_light_imports.py` checks it.
"""

__version__ = "0.1.0"
