// Scene geometry in the scene frame (metres, radians): obstacle footprints and hit tests.

export function obstacleYaw(ob) {
  if (typeof ob.yaw === "number") return ob.yaw;
  const q = ob.quaternion;
  if (Array.isArray(q) && q.length === 4) {
    const [x, y, z, w] = q; // (x, y, z, w): the rotation's heading about +z
    return Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
  }
  return 0;
}

export function rectCorners(cx, cy, sx, sy, yaw) {
  const c = Math.cos(yaw), s = Math.sin(yaw);
  return [[1, 1], [-1, 1], [-1, -1], [1, -1]].map(([a, b]) => {
    const u = (a * sx) / 2, v = (b * sy) / 2;
    return [cx + c * u - s * v, cy + s * u + c * v];
  });
}

// world point -> the obstacle's local (u, v)
export function toLocal(ob, x, y) {
  const yaw = obstacleYaw(ob);
  const c = Math.cos(yaw), s = Math.sin(yaw);
  const dx = x - ob.center[0], dy = y - ob.center[1];
  return [c * dx + s * dy, -s * dx + c * dy];
}

export function fromLocal(ob, u, v) {
  const yaw = obstacleYaw(ob);
  const c = Math.cos(yaw), s = Math.sin(yaw);
  return [ob.center[0] + c * u - s * v, ob.center[1] + s * u + c * v];
}

export function insideObstacle(ob, x, y) {
  const [u, v] = toLocal(ob, x, y);
  return Math.abs(u) <= ob.size[0] / 2 && Math.abs(v) <= ob.size[1] / 2;
}

// handles of a selected obstacle, in world coordinates: rotate (beyond +u), resize (corner)
export function handles(ob, rotateOffsetM) {
  return {
    rotate: fromLocal(ob, ob.size[0] / 2 + rotateOffsetM, 0),
    resize: fromLocal(ob, ob.size[0] / 2, ob.size[1] / 2),
  };
}

export function wellFormedObstacle(ob) {
  const nums = (a, n) => Array.isArray(a) && a.length === n && a.every((v) => typeof v === "number");
  return ob !== null && typeof ob === "object" && nums(ob.center, 3) && nums(ob.size, 3);
}

export const round3 = (v) => Math.round(v * 1000) / 1000;
