"""Files a job publishes: meshes (ply, glb, obj), surfels (2DGS and 3DGS PLY), cameras."""
