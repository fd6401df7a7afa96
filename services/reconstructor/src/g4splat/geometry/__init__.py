"""Camera geometry as pure functions, shapes in each docstring: projection and unprojection
(`projection`, batched torch), rays, normals and curvature from depth (`depth`, torch), and
planes seen from a camera, ray/plane depth (`planes`, numpy). OpenCV camera axes (x right,
y down, z forward), world-to-camera 4x4 extrinsics, pixel centres at integer coordinates."""
