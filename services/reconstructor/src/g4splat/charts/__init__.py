"""MAtCha chart alignment: per-view depth charts deformed to agree with the sparse points and
with each other, with their normals, curvature and cross-view visibility counts."""
