// A three.js mannequin driven by a live gestus session: subscribes to
// WS /v1/sessions/{id}/frames (?session=…, default `mic`), builds the figure
// from the `session` message's skeleton (a node per joint at its rest
// offset, a capsule per bone) and sets each `frame`'s local quaternions on
// the nodes. The identity is the rest pose, so nothing else is needed.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const params = new URLSearchParams(location.search);
const server = new URL(params.get("server") ?? "http://127.0.0.1:8040");
const session = params.get("session") ?? "mic";
const info = document.getElementById("info");
const canvas = document.getElementById("view");

const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setSize(canvas.width, canvas.height, false);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xffffff);
scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8a80, 1.8));
const sun = new THREE.DirectionalLight(0xffffff, 2);
sun.position.set(1.5, 4, 3);
scene.add(sun);
const floor = new THREE.Mesh(new THREE.CircleGeometry(2, 40), new THREE.MeshStandardMaterial({ color: 0xe9e7e1 }));
floor.rotation.x = -Math.PI / 2;
scene.add(floor);
const camera = new THREE.PerspectiveCamera(35, canvas.width / canvas.height, 0.05, 50);
camera.position.set(1, 1.4, 3.5);
const controls = new OrbitControls(camera, canvas);
controls.target.set(0, 1.05, 0);
controls.update();

const METRES = { m: 1, cm: 0.01, mm: 0.001 };
const COLOURS = { left: 0x2563eb, right: 0xea580c, body: 0xb4b0a6 };
let figure = null; // the mannequin's root group
let bones = new Map(); // VRM bone name → node

// One node per joint; a capsule from each joint to each child, coloured by
// the side of the bone that turns it.
function mannequin(skeleton) {
  const scale = METRES[skeleton.units] ?? 1;
  const root = new THREE.Group();
  if (skeleton.up_axis === "z") root.rotation.x = -Math.PI / 2;
  const vrmOf = new Map(Object.entries(skeleton.bones).map(([name, b]) => [b.index, name]));
  const nodes = [];
  const sides = [];
  bones = new Map();
  skeleton.joints.forEach((joint, i) => {
    const node = new THREE.Object3D();
    node.position.fromArray(joint.offset).multiplyScalar(scale);
    const parent = joint.parent ?? null;
    (parent === null ? root : nodes[parent]).add(node);
    nodes[i] = node;
    const vrm = vrmOf.get(i);
    if (vrm) bones.set(vrm, node);
    sides[i] = vrm ? (vrm.startsWith("left") ? "left" : vrm.startsWith("right") ? "right" : "body") : sides[parent] ?? "body";
    const length = node.position.length();
    if (parent !== null && length > 1e-4) {
      const radius = sides[parent] === "body" ? 0.05 : 0.032;
      const capsule = new THREE.Mesh(
        new THREE.CapsuleGeometry(radius, Math.max(length - 2 * radius, 0.001), 4, 12),
        new THREE.MeshStandardMaterial({ color: COLOURS[sides[parent]] }),
      );
      capsule.position.copy(node.position).multiplyScalar(0.5);
      capsule.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), node.position.clone().normalize());
      nodes[parent].add(capsule);
    }
  });
  return root;
}

function connect() {
  const url = new URL(`/v1/sessions/${encodeURIComponent(session)}/frames`, server);
  url.protocol = url.protocol === "https:" ? "wss:" : "ws:";
  // Frames on three.js's conventions (Y up, metres) where the server lets a
  // subscriber choose; the mannequin takes any skeleton profile either way.
  url.searchParams.set("skeleton", "vrm");
  if (params.get("token")) url.searchParams.set("token", params.get("token"));
  const ws = new WebSocket(url);
  let frames = 0;
  ws.onmessage = (e) => {
    const m = JSON.parse(e.data);
    if (m.type === "session") {
      if (figure) scene.remove(figure);
      figure = mannequin(m.skeleton);
      scene.add(figure);
      dirty = true;
      info.textContent = `session ${m.id} (${m.skeleton.profile} skeleton)`;
    } else if (m.type === "frame") {
      for (const [name, q] of Object.entries(m.bones)) bones.get(name)?.quaternion.fromArray(q);
      dirty = true;
      frames += 1;
      info.dataset.frames = String(frames);
      info.textContent = `session ${session}: frame ${m.seq}, gesture class ${m.class}`;
    } else if (m.type === "end") {
      info.textContent = `session ${session} ended after ${m.frames} frames`;
    } else if (m.type === "error") {
      info.textContent = `${m.code}: ${m.message}`;
    }
  };
  ws.onerror = () => (info.textContent = `cannot reach ${url.origin}: is \`gestus serve\` running, and this page's origin allowed?`);
}

// Drawn when something moved: a frame, or the camera.
let dirty = true;
controls.addEventListener("change", () => (dirty = true));
renderer.setAnimationLoop(() => {
  if (dirty) renderer.render(scene, camera);
  dirty = false;
});
connect();
