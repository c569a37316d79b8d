// Writes a minimal valid VRM 1.0 avatar: a glTF 2.0 binary (.glb) whose
// node tree is a humanoid in the VRM rest pose (T-pose, facing +Z, the
// character's left at +X, metres), with a box mesh hung on each bone and
// the `VRMC_vrm` extension (specVersion 1.0, meta, humanoid.humanBones).
// The browser test drops it on the demo page, so that no avatar file of
// anyone's needs shipping. Also usable by hand:
//
//   node make-vrm.mjs OUT.vrm

import { writeFileSync } from "node:fs";

// name, parent, translation from the parent, the box's centre and size in
// the bone's frame, its material.
const BONES = [
  ["hips", null, [0, 0.95, 0], [0, 0.04, 0], [0.3, 0.14, 0.18], "body"],
  ["spine", "hips", [0, 0.1, 0], [0, 0.08, 0], [0.28, 0.15, 0.17], "body"],
  ["chest", "spine", [0, 0.15, 0], [0, 0.1, 0], [0.34, 0.2, 0.2], "body"],
  ["neck", "chest", [0, 0.2, 0], [0, 0.04, 0], [0.08, 0.08, 0.08], "body"],
  ["head", "neck", [0, 0.08, 0], [0, 0.12, 0.01], [0.2, 0.24, 0.22], "body"],
  ["leftShoulder", "chest", [0.04, 0.17, 0], [0.06, 0, 0], [0.12, 0.07, 0.07], "body"],
  ["leftUpperArm", "leftShoulder", [0.12, 0, 0], [0.13, 0, 0], [0.26, 0.08, 0.08], "left"],
  ["leftLowerArm", "leftUpperArm", [0.26, 0, 0], [0.115, 0, 0], [0.23, 0.07, 0.07], "left"],
  ["leftHand", "leftLowerArm", [0.23, 0, 0], [0.045, 0, 0], [0.09, 0.03, 0.07], "left"],
  ["rightShoulder", "chest", [-0.04, 0.17, 0], [-0.06, 0, 0], [0.12, 0.07, 0.07], "body"],
  ["rightUpperArm", "rightShoulder", [-0.12, 0, 0], [-0.13, 0, 0], [0.26, 0.08, 0.08], "right"],
  ["rightLowerArm", "rightUpperArm", [-0.26, 0, 0], [-0.115, 0, 0], [0.23, 0.07, 0.07], "right"],
  ["rightHand", "rightLowerArm", [-0.23, 0, 0], [-0.045, 0, 0], [0.09, 0.03, 0.07], "right"],
  ["leftUpperLeg", "hips", [0.09, -0.05, 0], [0, -0.21, 0], [0.11, 0.42, 0.11], "body"],
  ["leftLowerLeg", "leftUpperLeg", [0, -0.42, 0], [0, -0.21, 0], [0.09, 0.42, 0.09], "body"],
  ["leftFoot", "leftLowerLeg", [0, -0.42, 0], [0, -0.03, 0.05], [0.09, 0.06, 0.2], "body"],
  ["rightUpperLeg", "hips", [-0.09, -0.05, 0], [0, -0.21, 0], [0.11, 0.42, 0.11], "body"],
  ["rightLowerLeg", "rightUpperLeg", [0, -0.42, 0], [0, -0.21, 0], [0.09, 0.42, 0.09], "body"],
  ["rightFoot", "rightLowerLeg", [0, -0.42, 0], [0, -0.03, 0.05], [0.09, 0.06, 0.2], "body"],
];
const MATERIALS = { body: [0.55, 0.6, 0.66, 1], left: [0.15, 0.39, 0.92, 1], right: [0.92, 0.35, 0.05, 1] };

// A unit box centred on the origin: 24 vertices (flat normals), 36 indices.
function box() {
  const positions = [];
  const normals = [];
  const indices = [];
  for (let axis = 0; axis < 3; axis++) {
    for (const sign of [1, -1]) {
      const n = [0, 0, 0];
      n[axis] = sign;
      const u = [0, 0, 0];
      const v = [0, 0, 0];
      u[(axis + 1) % 3] = 1;
      v[(axis + 2) % 3] = sign;
      const base = positions.length / 3;
      for (const [a, b] of [[-1, -1], [1, -1], [1, 1], [-1, 1]]) {
        for (let k = 0; k < 3; k++) positions.push(0.5 * (n[k] + a * u[k] + b * v[k]));
        normals.push(...n);
      }
      indices.push(base, base + 1, base + 2, base, base + 2, base + 3);
    }
  }
  return { positions: new Float32Array(positions), normals: new Float32Array(normals), indices: new Uint16Array(indices) };
}

function glb(json, bin) {
  const pad = (buf, byte) => Buffer.concat([buf, Buffer.alloc((4 - (buf.length % 4)) % 4, byte)]);
  const jsonChunk = pad(Buffer.from(JSON.stringify(json)), 0x20);
  const binChunk = pad(bin, 0);
  const header = Buffer.alloc(12);
  header.writeUInt32LE(0x46546c67, 0); // "glTF"
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(12 + 8 + jsonChunk.length + 8 + binChunk.length, 8);
  const chunk = (type, data) => {
    const h = Buffer.alloc(8);
    h.writeUInt32LE(data.length, 0);
    h.writeUInt32LE(type, 4);
    return Buffer.concat([h, data]);
  };
  return Buffer.concat([header, chunk(0x4e4f534a, jsonChunk), chunk(0x004e4942, binChunk)]);
}

export function makeVrm() {
  const { positions, normals, indices } = box();
  const bin = Buffer.concat([Buffer.from(positions.buffer), Buffer.from(normals.buffer), Buffer.from(indices.buffer)]);
  const materialNames = Object.keys(MATERIALS);
  const nodes = BONES.map(([name, , translation]) => ({ name, translation, children: [] }));
  const index = new Map(BONES.map(([name], i) => [name, i]));
  const scene = [];
  BONES.forEach(([, parent, , centre, size, mat], i) => {
    if (parent === null) scene.push(i);
    else nodes[index.get(parent)].children.push(i);
    nodes.push({ name: `${BONES[i][0]}_box`, mesh: materialNames.indexOf(mat), translation: centre, scale: size });
    nodes[i].children.push(nodes.length - 1);
  });
  for (const n of nodes) if (n.children?.length === 0) delete n.children;
  const json = {
    asset: { version: "2.0", generator: "gestus tests/browser/make-vrm.mjs" },
    extensionsUsed: ["VRMC_vrm"],
    scene: 0,
    scenes: [{ nodes: scene }],
    nodes,
    meshes: materialNames.map((m, i) => ({
      name: m,
      primitives: [{ attributes: { POSITION: 0, NORMAL: 1 }, indices: 2, material: i }],
    })),
    materials: materialNames.map((m) => ({
      name: m,
      pbrMetallicRoughness: { baseColorFactor: MATERIALS[m], metallicFactor: 0, roughnessFactor: 0.6 },
    })),
    buffers: [{ byteLength: bin.length }],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: positions.byteLength, target: 34962 },
      { buffer: 0, byteOffset: positions.byteLength, byteLength: normals.byteLength, target: 34962 },
      { buffer: 0, byteOffset: positions.byteLength + normals.byteLength, byteLength: indices.byteLength, target: 34963 },
    ],
    accessors: [
      { bufferView: 0, componentType: 5126, count: 24, type: "VEC3", min: [-0.5, -0.5, -0.5], max: [0.5, 0.5, 0.5] },
      { bufferView: 1, componentType: 5126, count: 24, type: "VEC3" },
      { bufferView: 2, componentType: 5123, count: 36, type: "SCALAR" },
    ],
    extensions: {
      VRMC_vrm: {
        specVersion: "1.0",
        meta: {
          name: "gestus test figure",
          version: "1",
          authors: ["gestus tests"],
          licenseUrl: "https://vrm.dev/licenses/1.0/",
          avatarPermission: "everyone",
          commercialUsage: "corporation",
          allowRedistribution: true,
          modification: "allowModificationRedistribution",
        },
        humanoid: { humanBones: Object.fromEntries(BONES.map(([name], i) => [name, { node: i }])) },
      },
    },
  };
  return glb(json, bin);
}

if (import.meta.url === `file://${process.argv[1]}`) {
  const out = process.argv[2];
  if (!out) {
    console.error("usage: node make-vrm.mjs OUT.vrm");
    process.exit(2);
  }
  writeFileSync(out, makeVrm());
}
