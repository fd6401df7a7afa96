"""Single-view room structure for views no other view overlaps (weight-free).

Line segments (LSD) -> one Manhattan frame for the scene, estimated jointly over every view
with its known rotation -> a per-pixel orientation map by line sweeping (Lee, Hebert and
Kanade, CVPR 2009), cut by superpixels -> plane offsets from the rest of the scene (floor and
ceiling heights, walls and objects from their floor or ceiling contact) -> ray-cast depth,
normals and confidence. Pure functions over arrays; the planes stage calls them.
"""
