"""Evaluation of a reconstruction against a scene's ground truth (`g4splat eval`).

Numerical cores (`mesh_metrics`, `image_metrics`, `depth_metrics`, `lpips_vgg`) take arrays and
return frozen dataclasses; `evaluate` reads an output folder and a scene and assembles
`metrics.json`; `table` prints it. Importing this package loads nothing heavy.
"""
