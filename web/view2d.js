// The 2-D view, where WebGL 2 is missing: the skeleton's arms drawn on a
// canvas, front and side view, by forward kinematics of the `session`
// message's skeleton and each `frame`'s local quaternions.

// ---------------------------------------------------------------- quaternions
// [x, y, z, w], Hamilton product, acting on column vectors (BVH convention).

function qmul(a, b) {
  const [ax, ay, az, aw] = a;
  const [bx, by, bz, bw] = b;
  return [
    aw * bx + ax * bw + ay * bz - az * by,
    aw * by - ax * bz + ay * bw + az * bx,
    aw * bz + ax * by - ay * bx + az * bw,
    aw * bw - ax * bx - ay * by - az * bz,
  ];
}

function qrotate(q, v) {
  const [x, y, z, w] = q;
  // v + 2w(u×v) + 2u×(u×v), u = (x, y, z)
  const tx = 2 * (y * v[2] - z * v[1]);
  const ty = 2 * (z * v[0] - x * v[2]);
  const tz = 2 * (x * v[1] - y * v[0]);
  return [
    v[0] + w * tx + (y * tz - z * ty),
    v[1] + w * ty + (z * tx - x * tz),
    v[2] + w * tz + (x * ty - y * tx),
  ];
}

const IDENTITY = [0, 0, 0, 1];

// ------------------------------------------------------------------- skeleton

// The session's skeleton: joints in BVH order (each parent before its
// children), offsets from the parent, and the VRM bones the frames rotate.
class Skeleton {
  constructor(spec) {
    this.joints = spec.joints;
    this.up = { x: 0, y: 1, z: 2 }[spec.up_axis] ?? 1;
    // Front view: across is x (or y when x is up), depth is the remaining axis.
    this.across = this.up === 0 ? 1 : 0;
    this.depth = 3 - this.up - this.across;
    this.boneOfJoint = new Map();
    for (const [vrm, b] of Object.entries(spec.bones)) this.boneOfJoint.set(b.index, vrm);
    // Arm bones (and what hangs off them, e.g. fingers) in the arm's colour.
    this.side = [];
    this.joints.forEach((j, i) => {
      const vrm = this.boneOfJoint.get(i);
      const parentSide = j.parent === null || j.parent === undefined ? "body" : this.side[j.parent];
      this.side[i] = vrm ? sideOf(vrm) : parentSide;
    });
    const rest = this.positions(new Map());
    this.frame = bounds(rest, this);
  }

  // World positions for the local rotations `bones` (VRM name → quaternion);
  // other joints stay at rest (identity).
  positions(bones) {
    const rot = new Array(this.joints.length);
    const pos = new Array(this.joints.length);
    this.joints.forEach((j, i) => {
      const local = bones.get(this.boneOfJoint.get(i)) ?? IDENTITY;
      if (j.parent === null || j.parent === undefined) {
        rot[i] = local;
        pos[i] = j.offset.slice();
      } else {
        const o = qrotate(rot[j.parent], j.offset);
        const p = pos[j.parent];
        pos[i] = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
        rot[i] = qmul(rot[j.parent], local);
      }
    });
    return pos;
  }
}

function sideOf(vrm) {
  if (vrm.startsWith("left")) return "left";
  if (vrm.startsWith("right")) return "right";
  return "body";
}

// A square-ish box around the rest pose, wide enough for the arms' reach.
function bounds(pos, sk) {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const p of pos) for (let a = 0; a < 3; a++) {
    lo[a] = Math.min(lo[a], p[a]);
    hi[a] = Math.max(hi[a], p[a]);
  }
  const height = hi[sk.up] - lo[sk.up] || 1;
  const centre = [0, 1, 2].map((a) => (lo[a] + hi[a]) / 2);
  return { centre, half: Math.max(height, hi[sk.across] - lo[sk.across]) * 0.58 };
}

// --------------------------------------------------------------------- drawing

const COLOURS = { left: "#2563eb", right: "#ea580c", body: "#9ca3af" };

function draw(canvas, sk, bones) {
  const ctx = canvas.getContext("2d");
  const { width, height } = canvas;
  ctx.clearRect(0, 0, width, height);
  if (!sk) {
    ctx.fillStyle = "#9ca3af";
    ctx.font = "16px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("start the microphone or drop a WAV file", width / 2, height / 2);
    return;
  }
  const pos = sk.positions(bones);
  const frontW = Math.round(width * 0.64);
  view(ctx, sk, pos, { x: 0, w: frontW, h: height, horizontal: sk.across, sign: 1, title: "front" });
  view(ctx, sk, pos, { x: frontW, w: width - frontW, h: height, horizontal: sk.depth, sign: 1, title: "side" });
}

function view(ctx, sk, pos, v) {
  const { centre, half } = sk.frame;
  const scale = (Math.min(v.w, v.h) / 2 / half) * 0.95;
  const cx = v.x + v.w / 2;
  const cy = v.h / 2;
  const at = (p) => [cx + v.sign * (p[v.horizontal] - centre[v.horizontal]) * scale, cy - (p[sk.up] - centre[sk.up]) * scale];

  ctx.save();
  ctx.beginPath();
  ctx.rect(v.x, 0, v.w, v.h);
  ctx.clip();
  if (v.x > 0) {
    ctx.strokeStyle = "#e5e3dc";
    ctx.beginPath();
    ctx.moveTo(v.x + 0.5, 12);
    ctx.lineTo(v.x + 0.5, v.h - 12);
    ctx.stroke();
  }
  ctx.fillStyle = "#9ca3af";
  ctx.font = "13px system-ui, sans-serif";
  ctx.textAlign = "left";
  ctx.fillText(v.title, v.x + 12, 22);
  ctx.lineCap = "round";
  // Body first, arms on top. The segment parent → joint moves with the
  // parent's rotation, so it takes the parent's colour.
  for (const pass of ["body", "arms"]) {
    sk.joints.forEach((j, i) => {
      if (j.parent === null || j.parent === undefined) return;
      const side = sk.side[j.parent];
      if ((side === "body") !== (pass === "body")) return;
      const [x0, y0] = at(pos[j.parent]);
      const [x1, y1] = at(pos[i]);
      ctx.strokeStyle = COLOURS[side];
      ctx.lineWidth = pass === "body" ? 5 : 7;
      ctx.beginPath();
      ctx.moveTo(x0, y0);
      ctx.lineTo(x1, y1);
      ctx.stroke();
    });
  }
  sk.joints.forEach((j, i) => {
    const [x, y] = at(pos[i]);
    const isBone = sk.boneOfJoint.has(i);
    ctx.fillStyle = isBone ? COLOURS[sk.side[i]] : "#6b7280";
    ctx.beginPath();
    ctx.arc(x, y, isBone ? 6 : 3.5, 0, 2 * Math.PI);
    ctx.fill();
  });
  ctx.restore();
}

// ----------------------------------------------------------------------- view

// What demo.js drives: the session's skeleton, then each frame's bones.
export class View2D {
  constructor(canvas) {
    this.kind = "2d";
    this.canvas = canvas;
    this.frames = 0;
    this.skeleton = null;
    this.pose = new Map();
    const loop = () => {
      draw(this.canvas, this.skeleton, this.pose);
      requestAnimationFrame(loop);
    };
    loop();
  }

  session(spec) {
    this.skeleton = new Skeleton(spec);
    this.pose = new Map();
  }

  frame(bones) {
    this.frames += 1;
    this.pose = new Map(Object.entries(bones));
  }
}
