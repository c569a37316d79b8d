// The 3-D view (three.js, lit, orbitable): a mannequin built from the
// `session` message's skeleton, or a dropped `.vrm` avatar (three-vrm), the
// arms set from each `frame`'s local quaternions. The page's sessions are on
// the `vrm` profile (Y up, metres, facing +Z, T-pose with identity rest
// rotations): three.js's own conventions, and exactly what three-vrm's
// normalised bones take. A watched session on another profile still drives
// the mannequin (its units and up axis are read from the skeleton; a
// left-handed one, `unity` or `ue5`, shows mirrored); the avatar only takes
// `vrm` and `vrm0` frames.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { VRMLoaderPlugin, VRMUtils } from "@pixiv/three-vrm";

const METRES_PER_UNIT = { m: 1, cm: 0.01, mm: 0.001 };
const COLOURS = { left: 0x2563eb, right: 0xea580c, body: 0xb4b0a6, joint: 0x6b7280 };
const RADIUS = { arm: 0.032, limb: 0.05, torso: 0.085, joint: 0.042, head: 0.11 };

function sideOf(vrm) {
  if (vrm.startsWith("left")) return "left";
  if (vrm.startsWith("right")) return "right";
  return "body";
}

const material = (colour) => new THREE.MeshStandardMaterial({ color: colour, roughness: 0.55, metalness: 0.05 });

// A capsule from the origin to `to`, in the frame of the node it is added to.
function limb(to, radius, colour) {
  const length = to.length();
  const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(radius, Math.max(length - 2 * radius, 0.001), 4, 12), material(colour));
  mesh.position.copy(to).multiplyScalar(0.5);
  mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), to.clone().normalize());
  mesh.castShadow = true;
  return mesh;
}

function ball(radius, colour) {
  const mesh = new THREE.Mesh(new THREE.SphereGeometry(radius, 20, 14), material(colour));
  mesh.castShadow = true;
  return mesh;
}

// The mannequin: one node per joint at its rest offset (so a frame's local
// rotation goes straight onto the node), a capsule from each joint to each
// child, spheres at the joints, a head on the top of the spine.
function mannequin(spec) {
  const scale = METRES_PER_UNIT[spec.units] ?? 1;
  const root = new THREE.Group();
  // three.js is Y up; a Z-up skeleton stands up by a quarter turn about X.
  if (spec.up_axis === "z") root.rotation.x = -Math.PI / 2;
  const vrmOf = new Map(Object.entries(spec.bones).map(([vrm, b]) => [b.index, vrm]));
  const nodes = [];
  const sides = [];
  const bones = new Map();
  const children = spec.joints.map(() => 0);
  spec.joints.forEach((j) => {
    if (j.parent !== null && j.parent !== undefined) children[j.parent] += 1;
  });
  spec.joints.forEach((j, i) => {
    const parent = j.parent ?? null;
    const node = new THREE.Object3D();
    node.name = j.name;
    node.position.fromArray(j.offset).multiplyScalar(scale);
    (parent === null ? root : nodes[parent]).add(node);
    nodes[i] = node;
    const vrm = vrmOf.get(i);
    if (vrm) bones.set(vrm, node);
    sides[i] = vrm ? sideOf(vrm) : parent === null ? "body" : sides[parent];
    if (parent !== null && node.position.length() > 1e-4) {
      // The segment parent → joint turns with the parent: its colour.
      const side = sides[parent];
      const onSpine = Math.abs(node.position.x) < 0.02 && Math.abs(node.position.z) < 0.02 && side === "body";
      const radius = side !== "body" ? RADIUS.arm : onSpine && !/leg|knee|foot|thigh|calf|toe/i.test(j.name) ? RADIUS.torso : RADIUS.limb;
      nodes[parent].add(limb(node.position.clone(), radius, COLOURS[side]));
    }
    node.add(ball(vrm ? RADIUS.joint : RADIUS.joint * 0.8, vrm ? COLOURS[sides[i]] : COLOURS.joint));
  });
  // The head: on the topmost joint with no children.
  root.updateMatrixWorld(true);
  let top = null;
  nodes.forEach((n, i) => {
    if (children[i] === 0 && sides[i] === "body") {
      const y = n.getWorldPosition(new THREE.Vector3()).y;
      if (!top || y > top.y) top = { node: n, y };
    }
  });
  if (top) {
    const head = ball(RADIUS.head, COLOURS.body);
    head.position.set(0, RADIUS.head, 0);
    top.node.add(head);
  }
  return { root, bones };
}

export class View3D {
  constructor(canvas) {
    this.kind = "3d";
    this.frames = 0;
    this.spec = null;
    this.pose = {};
    this.figure = null; // { root, bones }
    this.vrm = null;
    this.dirty = true;

    const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    renderer.setSize(canvas.width, canvas.height, false);
    renderer.shadowMap.enabled = true;
    this.renderer = renderer;

    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0xffffff);
    scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8a80, 1.8));
    const sun = new THREE.DirectionalLight(0xffffff, 2.2);
    sun.position.set(1.5, 4, 3);
    sun.castShadow = true;
    sun.shadow.mapSize.set(1024, 1024);
    Object.assign(sun.shadow.camera, { left: -1.5, right: 1.5, top: 2.5, bottom: -0.5, near: 0.5, far: 10 });
    scene.add(sun);
    const floor = new THREE.Mesh(new THREE.CircleGeometry(2.2, 48), new THREE.MeshStandardMaterial({ color: 0xe9e7e1, roughness: 0.9 }));
    floor.rotation.x = -Math.PI / 2;
    floor.receiveShadow = true;
    scene.add(floor);
    const grid = new THREE.GridHelper(4.4, 22, 0xd3d0c8, 0xdedbd4);
    grid.position.y = 0.001;
    scene.add(grid);
    this.scene = scene;

    this.camera = new THREE.PerspectiveCamera(35, canvas.width / canvas.height, 0.05, 50);
    this.camera.position.set(1.1, 1.45, 3.6);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0, 1.05, 0);
    this.controls.update();
    this.controls.addEventListener("change", () => (this.dirty = true));

    // Drawn only when something moved (a frame, the camera), and for a
    // second after, while the avatar's spring bones settle: WebGL on the
    // CPU (SwiftShader) cannot afford 60 idle frames a second.
    const clock = new THREE.Clock();
    let settle = 0;
    const loop = () => {
      const dt = clock.getDelta();
      if (this.dirty) settle = 1;
      if (settle > 0) {
        this.vrm?.update(dt);
        renderer.render(scene, this.camera);
        settle -= dt;
      }
      this.dirty = false;
      requestAnimationFrame(loop);
    };
    loop();
  }

  session(spec) {
    if (this.figure) {
      this.scene.remove(this.figure.root);
      this.figure.root.traverse((o) => {
        o.geometry?.dispose();
        o.material?.dispose();
      });
    }
    this.spec = spec;
    this.pose = {};
    this.figure = mannequin(spec);
    this.figure.root.visible = !this.vrm;
    this.scene.add(this.figure.root);
    this.apply();
  }

  frame(bones) {
    this.frames += 1;
    this.pose = bones;
    this.apply();
  }

  // The avatar takes frames on its own conventions only (see the top).
  get avatarDriven() {
    return Boolean(this.vrm && (this.spec?.profile === "vrm" || this.spec?.profile === "vrm0"));
  }

  apply() {
    const rotation = (name) => this.pose[name] ?? [0, 0, 0, 1];
    if (this.figure) for (const [name, node] of this.figure.bones) node.quaternion.fromArray(rotation(name));
    if (this.avatarDriven) {
      // After VRMUtils.rotateVRM0 every avatar faces +Z: `vrm0` frames (a
      // half turn about Y from `vrm`) are turned back.
      const flip = this.spec.profile === "vrm0";
      for (const name of Object.keys(this.spec.bones)) {
        const node = this.vrm.humanoid.getNormalizedBoneNode(name);
        const [x, y, z, w] = rotation(name);
        node?.quaternion.set(flip ? -x : x, y, flip ? -z : z, w);
      }
    }
    this.dirty = true;
  }

  // Loads a `.vrm` (VRM 1.0 or 0.x) and shows it instead of the mannequin.
  async loadVrm(bytes) {
    const loader = new GLTFLoader();
    loader.register((parser) => new VRMLoaderPlugin(parser));
    const gltf = await loader.parseAsync(bytes, "");
    const vrm = gltf.userData.vrm;
    if (!vrm) throw new Error("no VRM in this glTF (neither VRMC_vrm nor VRM extension)");
    VRMUtils.rotateVRM0(vrm);
    vrm.scene.traverse((o) => {
      if (o.isMesh) o.castShadow = true;
    });
    if (this.vrm) {
      this.scene.remove(this.vrm.scene);
      VRMUtils.deepDispose(this.vrm.scene);
    }
    this.vrm = vrm;
    this.scene.add(vrm.scene);
    if (this.figure) this.figure.root.visible = false;
    this.aim(vrm.scene);
    this.apply();
    return vrm;
  }

  // Points the camera at an avatar of any size.
  aim(object) {
    object.updateMatrixWorld(true);
    const box = new THREE.Box3().setFromObject(object);
    const height = Math.max(box.max.y - box.min.y, 0.1);
    const centre = box.getCenter(new THREE.Vector3());
    this.controls.target.copy(centre);
    this.camera.position.set(centre.x + height * 0.6, centre.y + height * 0.2, centre.z + height * 2.0);
    this.controls.update();
  }

  // The world rotation [x, y, z, w] of an upper arm (`left` or `right`):
  // the avatar's own bone once one is loaded (or `of` "mannequin": the
  // mannequin's, shown or not). For tests and the curious.
  upperArm(side, of = this.vrm ? "avatar" : "mannequin") {
    const name = `${side}UpperArm`;
    const node = of === "avatar" ? this.vrm?.humanoid.getRawBoneNode(name) : this.figure?.bones.get(name);
    if (!node) return null;
    node.updateWorldMatrix(true, false);
    return node.getWorldQuaternion(new THREE.Quaternion()).toArray();
  }
}
