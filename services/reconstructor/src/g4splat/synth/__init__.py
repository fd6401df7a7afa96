"""Procedural benchmark rooms standing in for Replica: furnished, textured, ray-cast.

`generator.generate_scene(kind, seed, config)` builds a scene in memory and
`writer.write_scene(root, scene)` writes it as a scene folder with ground truth; the
`g4splat scene synth` command runs both. Importing this package loads nothing heavy; the
rendering modules import Open3D.
"""
