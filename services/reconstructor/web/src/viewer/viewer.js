// The 3D viewer of a job: the mesh (three.js, GLTFLoader) or the splats (Spark), the cameras as
// frustums, orbit controls, fit to view and "look through this camera". Loaded on demand, so
// the job list never pays for three.js and Spark.

import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { SparkRenderer, SplatMesh } from '@sparkjsdev/spark';
import { cameraAxes, frustumLines, verticalFov } from './frustums.js';

export const COLOURS = { train: '#ff9f1c', generated: '#2ec4f1', selected: '#ff3366' };

export function createViewer(container) {
  const canvas = document.createElement('canvas');
  canvas.className = 'viewer-canvas';
  canvas.tabIndex = 0;
  canvas.setAttribute('aria-label', '3D view: drag to orbit, scroll to zoom, arrow keys to pan');
  container.append(canvas);

  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  renderer.setClearColor('#20242b');
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 1000);
  const controls = new OrbitControls(camera, canvas);
  controls.listenToKeyEvents(canvas);
  controls.enableDamping = false;
  const spark = new SparkRenderer({ renderer });
  scene.add(spark);

  let mesh = null;
  let splats = null;
  let frustums = null;
  let views = [];
  let selected = null;
  let layer = 'mesh';
  let showCameras = true;
  let wireframe = false;
  let frameRequested = false;
  let settleUntil = 0;
  let lastFrame = 0;

  // The mesh draws once per change. Spark sorts splats in a worker and draws the result on a
  // later frame, so with splats shown frames keep coming for SETTLE_MS after each change, at
  // most one per FRAME_MS (software WebGL spends the CPU that a steady loop would take).
  const SETTLE_MS = 1500;
  const FRAME_MS = 50;

  function frame(now) {
    frameRequested = false;
    if (layer === 'splats' && splats && now - lastFrame < FRAME_MS) {
      schedule();
      return;
    }
    lastFrame = now;
    renderer.render(scene, camera);
    if (layer === 'splats' && splats && now < settleUntil) schedule();
  }

  function schedule() {
    if (!frameRequested) {
      frameRequested = true;
      requestAnimationFrame(frame);
    }
  }

  function requestRender() {
    settleUntil = performance.now() + SETTLE_MS;
    schedule();
  }

  controls.addEventListener('change', requestRender);

  function resize() {
    const width = Math.max(1, container.clientWidth);
    const height = Math.max(1, container.clientHeight);
    renderer.setSize(width, height, false);
    camera.aspect = width / height;
    camera.updateProjectionMatrix();
    requestRender();
  }
  const observer = new ResizeObserver(resize);
  observer.observe(container);

  function contentBox() {
    const box = new THREE.Box3();
    if (layer === 'splats' && splats) box.copy(splats.getBoundingBox(true)).applyMatrix4(splats.matrixWorld);
    else if (mesh) box.expandByObject(mesh);
    if (box.isEmpty()) for (const v of views) box.expandByPoint(cameraAxes(v).centre);
    if (box.isEmpty()) box.set(new THREE.Vector3(-1, -1, -1), new THREE.Vector3(1, 1, 1));
    return box;
  }

  function sceneUp() {
    // The cameras' mean up direction: the scene frame's up axis is not fixed across inputs.
    const up = new THREE.Vector3();
    for (const v of views) up.sub(cameraAxes(v).down);
    return up.lengthSq() > 1e-8 ? up.normalize() : new THREE.Vector3(0, 1, 0);
  }

  function fit() {
    const sphere = contentBox().getBoundingSphere(new THREE.Sphere());
    const radius = Math.max(sphere.radius, 1e-3);
    const direction = camera.position.clone().sub(controls.target);
    if (direction.lengthSq() < 1e-12) direction.set(1, 1, 1);
    direction.normalize();
    const distance = radius / Math.sin((camera.fov * Math.PI) / 360);
    controls.target.copy(sphere.center);
    camera.position.copy(sphere.center).addScaledVector(direction, distance);
    camera.near = distance / 1000;
    camera.far = distance * 100;
    camera.updateProjectionMatrix();
    controls.update();
    requestRender();
  }

  function initialPose() {
    camera.up.copy(sceneUp());
    const sphere = contentBox().getBoundingSphere(new THREE.Sphere());
    const first = views[0] ? cameraAxes(views[0]) : null;
    const direction = first
      ? first.centre.clone().sub(sphere.center).normalize().addScaledVector(camera.up, 0.6).normalize()
      : new THREE.Vector3(1, 1, 1).normalize();
    controls.target.copy(sphere.center);
    camera.position.copy(sphere.center).add(direction);
    fit();
  }

  function rebuildFrustums() {
    if (frustums) {
      scene.remove(frustums);
      frustums.geometry.dispose();
      frustums.material.dispose();
      frustums = null;
    }
    if (!views.length) return;
    const radius = contentBox().getBoundingSphere(new THREE.Sphere()).radius;
    const depth = Math.max(radius * 0.08, 1e-3);
    frustums = frustumLines(views, depth, (v) => (v === selected ? COLOURS.selected : COLOURS[v.kind] || COLOURS.train));
    frustums.visible = showCameras;
    scene.add(frustums);
    requestRender();
  }

  function applyLayer() {
    if (mesh) mesh.visible = layer === 'mesh';
    if (splats) splats.visible = layer === 'splats';
    requestRender();
  }

  return {
    canvas,
    async loadMesh(buffer) {
      const gltf = await new GLTFLoader().parseAsync(buffer, '');
      mesh = gltf.scene;
      mesh.traverse((node) => {
        if (node.isMesh) {
          // The colours are the photos' own, baked per vertex: show them unlit.
          node.material = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide, wireframe });
        }
      });
      scene.add(mesh);
      applyLayer();
      rebuildFrustums();
    },
    async loadSplats(buffer) {
      splats = new SplatMesh({ fileBytes: new Uint8Array(buffer), fileName: 'splats_3dgs.ply' });
      await splats.initialized;
      scene.add(splats);
      container.dataset.splats = String(splats.packedSplats ? splats.packedSplats.numSplats : 0);
      applyLayer();
    },
    hasMesh: () => !!mesh,
    hasSplats: () => !!splats,
    setViews(list) {
      views = list;
      rebuildFrustums();
    },
    setLayer(name) {
      layer = name;
      applyLayer();
    },
    setWireframe(on) {
      wireframe = on;
      if (mesh) mesh.traverse((node) => node.isMesh && (node.material.wireframe = on));
      requestRender();
    },
    setCamerasVisible(on) {
      showCameras = on;
      if (frustums) frustums.visible = on;
      requestRender();
    },
    initialPose,
    fit,
    /** Look through `view`: its centre, direction, up and vertical field of view. */
    goTo(view) {
      selected = view;
      const axes = cameraAxes(view);
      const sphere = contentBox().getBoundingSphere(new THREE.Sphere());
      const ahead = Math.max(sphere.center.clone().sub(axes.centre).dot(axes.forward), sphere.radius * 0.2, 1e-3);
      camera.up.copy(axes.down).negate();
      camera.position.copy(axes.centre);
      camera.fov = verticalFov(view);
      camera.near = ahead / 1000;
      camera.far = ahead * 100;
      camera.updateProjectionMatrix();
      controls.target.copy(axes.centre).addScaledVector(axes.forward, ahead);
      controls.update();
      rebuildFrustums();
      requestRender();
    },
    render: requestRender,
    dispose() {
      observer.disconnect();
      controls.dispose();
      if (splats) splats.dispose();
      renderer.dispose();
      canvas.remove();
    },
  };
}
