// Camera frustums as line segments, from OpenCV world-to-camera extrinsics and pinhole intrinsics.

import * as THREE from 'three';

/** Camera-to-world 4x4 (THREE.Matrix4) of an OpenCV world-to-camera row-major 4x4 array. */
export function cameraToWorld(worldToCamera) {
  const m = new THREE.Matrix4().set(...worldToCamera.flat());
  return m.invert();
}

/** The view's centre, forward (+z) and up (-y) directions in world coordinates. */
export function cameraAxes(view) {
  const c2w = cameraToWorld(view.world_to_camera);
  const e = c2w.elements; // column-major
  return {
    centre: new THREE.Vector3(e[12], e[13], e[14]),
    right: new THREE.Vector3(e[0], e[1], e[2]),
    down: new THREE.Vector3(e[4], e[5], e[6]),
    forward: new THREE.Vector3(e[8], e[9], e[10]),
  };
}

/** Vertical field of view of the view, degrees. */
export function verticalFov(view) {
  return (2 * Math.atan(view.height / 2 / view.K[1][1]) * 180) / Math.PI;
}

/**
 * One LineSegments of the frustums of `views`, `depth` long, coloured per view by colourOf(view).
 * Each frustum: four edges from the centre, the image rectangle, and a tick on its top edge.
 */
export function frustumLines(views, depth, colourOf) {
  const positions = [];
  const colours = [];
  for (const view of views) {
    const c2w = cameraToWorld(view.world_to_camera);
    const [fx, fy, cx, cy] = [view.K[0][0], view.K[1][1], view.K[0][2], view.K[1][2]];
    const corner = (u, v) =>
      new THREE.Vector3(((u - cx) / fx) * depth, ((v - cy) / fy) * depth, depth).applyMatrix4(c2w);
    const centre = new THREE.Vector3(0, 0, 0).applyMatrix4(c2w);
    const w = view.width;
    const hgt = view.height;
    const c = [corner(0, 0), corner(w, 0), corner(w, hgt), corner(0, hgt)];
    const tick = corner(w / 2, -0.15 * hgt);
    const segments = [
      [centre, c[0]], [centre, c[1]], [centre, c[2]], [centre, c[3]],
      [c[0], c[1]], [c[1], c[2]], [c[2], c[3]], [c[3], c[0]],
      [c[0], tick], [tick, c[1]],
    ];
    const colour = new THREE.Color(colourOf(view));
    for (const [a, b] of segments) {
      positions.push(a.x, a.y, a.z, b.x, b.y, b.z);
      colours.push(colour.r, colour.g, colour.b, colour.r, colour.g, colour.b);
    }
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.Float32BufferAttribute(positions, 3));
  geometry.setAttribute('color', new THREE.Float32BufferAttribute(colours, 3));
  return new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ vertexColors: true, depthTest: true }));
}
