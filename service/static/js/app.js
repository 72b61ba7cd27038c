// The operator's page: a scene editor on a canvas (scene frame, metres), a live heatmap
// from POST /v1/estimate, exact verification and labelling, and an admin panel.
//
// State the browser tests read is on window.ersPage (see the bottom of this file).

import { api, ApiError } from "./api.js";
import { diverging, drawLegend, gridImage, viridis } from "./colormap.js";
import {
  handles, insideObstacle, obstacleYaw, rectCorners, round3, toLocal, wellFormedObstacle,
} from "./geometry.js";

const $ = (id) => document.getElementById(id);
const canvas = $("scene-canvas");
const ctx = canvas.getContext("2d");
const TOKEN_KEY = "ers.adminToken"; // sessionStorage only: never the URL or localStorage
const ROTATE_OFFSET_M = 0.06;
const HANDLE_PX = 7;
const MIN_DRAG_SIZE_M = 0.02;
const MAX_POLYGON_VERTICES = 64; // the API's limit (3 to 64 corners a polygon)
const POLL_MS = 500;

const DEFAULT_SCENE = {
  target: { radius: 0.04, height: 0.12 },
  obstacles: [
    { center: [0.3, 0.2, 0.1], size: [0.2, 0.2, 0.2], yaw: 0.5 },
    { center: [-0.25, 0.3, 0.15], size: [0.15, 0.3, 0.3], yaw: -0.3 },
  ],
  table: { center: [0.0, 0.45], size: [2.0, 1.0] },
  base_z: 0.0,
  grid: { x_min: -1, x_max: 1, y_min: -1, y_max: 1, nx: 20, ny: 20 },
};

const state = {
  scene: structuredClone(DEFAULT_SCENE),
  selected: 0,
  position: null, // [x, y] m of the wheelchair now, or null
  show: "ers",
  editSeq: 0, // incremented by every edit
  editTimes: new Map(), // seq -> performance.now() of the edit
  inFlight: false,
  pending: false,
  estimate: null, // last answer drawn
  estimateSeq: -1, // the edit it answers
  estimateGrid: null, // the grid it was computed on
  fieldErrors: [],
  lastError: null,
  lastRoundTripMs: null,
  roundTrips: [],
  verified: null, // { seq, list }
  drawing: null, // { kind: "keep_out" | "allowed_region", points: [[x, y], ...] } while drawing
  label: null, // { id, status, progress, are }
  adminToken: null,
  banners: {},
};

// --- view transform --------------------------------------------------------------------
function viewBounds() {
  const g = state.scene.grid || DEFAULT_SCENE.grid;
  // the grid and the target (origin) are always in view; obstacles may leave it
  const x0 = Math.min(num(g.x_min, -1), -0.15), x1 = Math.max(num(g.x_max, 1), 0.15);
  const y0 = Math.min(num(g.y_min, -1), -0.15), y1 = Math.max(num(g.y_max, 1), 0.15);
  const m = 0.08 * Math.max(x1 - x0, y1 - y0);
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const half = Math.max(x1 - x0, y1 - y0) / 2 + m;
  return { x0: cx - half, y0: cy - half, span: 2 * half };
}
function num(v, dflt) {
  return typeof v === "number" && Number.isFinite(v) ? v : dflt;
}
function toPx(x, y) {
  const b = viewBounds();
  return [((x - b.x0) / b.span) * canvas.width, canvas.height - ((y - b.y0) / b.span) * canvas.height];
}
function toWorld(px, py) {
  const b = viewBounds();
  return [b.x0 + (px / canvas.width) * b.span, b.y0 + ((canvas.height - py) / canvas.height) * b.span];
}
function metresPerPx() {
  return viewBounds().span / canvas.width;
}

// --- drawing ---------------------------------------------------------------------------
function stale() {
  return state.estimate === null || state.estimateSeq !== state.editSeq || state.lastError !== null;
}

function draw() {
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  drawHeatmap();
  drawAxes();
  drawTable();
  drawRegions();
  drawObstacles();
  drawTarget();
  drawMarkers();
  const isStale = stale();
  $("stale-note").hidden = !isStale || state.estimate === null;
  $("stale-note").textContent = state.lastError ? "not current: the last estimate failed" : "not current: updating";
  canvas.dataset.stale = String(isStale);
  // the figures below the map belong to the map: greyed with it when it is not current
  $("status").classList.toggle("stale", isStale && state.estimate !== null);
}

function drawHeatmap() {
  const e = state.estimate;
  const g = state.estimateGrid;
  if (!e || !g) return;
  const values = state.show === "std" ? e.std : e.ers;
  let scale = 1;
  if (state.show === "std") {
    scale = Math.max(1e-9, ...values.map((r) => Math.max(...r)));
  }
  const img = gridImage(values, (v) => viridis(v / scale));
  const [ax, ay] = toPx(g.x_min, g.y_max);
  const [bx, by] = toPx(g.x_max, g.y_min);
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(img, ax, ay, bx - ax, by - ay);
  if (stale()) {
    ctx.fillStyle = "rgba(235,235,235,0.72)"; // greyed: not the current scene's map
    ctx.fillRect(ax, ay, bx - ax, by - ay);
  }
  $("legend-max").textContent = state.show === "std" ? scale.toFixed(3) : "1";
  $("legend-title").textContent = state.show === "std"
    ? "spread of the trees' ERS estimates (std, ERS units)"
    : "estimated ERS (0 to 1, unitless)";
}

function drawAxes() {
  const [ox, oy] = toPx(0, 0);
  ctx.strokeStyle = "rgba(0,0,0,0.25)";
  ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(0, oy); ctx.lineTo(canvas.width, oy);
  ctx.moveTo(ox, 0); ctx.lineTo(ox, canvas.height);
  ctx.stroke();
  ctx.fillStyle = "rgba(0,0,0,0.6)";
  ctx.font = "11px system-ui, sans-serif";
  const b = viewBounds();
  for (let v = Math.ceil(b.x0 * 2) / 2; v <= b.x0 + b.span; v += 0.5) {
    const [px] = toPx(v, 0);
    ctx.fillText(`${v.toFixed(1)} m`, px + 2, canvas.height - 4);
  }
  for (let v = Math.ceil(b.y0 * 2) / 2; v <= b.y0 + b.span; v += 0.5) {
    const [, py] = toPx(0, v);
    ctx.fillText(`${v.toFixed(1)} m`, 3, py - 2);
  }
}

function polygon(points) {
  ctx.beginPath();
  points.forEach(([x, y], i) => {
    const [px, py] = toPx(x, y);
    if (i === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py);
  });
  ctx.closePath();
}

function drawTable() {
  const t = state.scene.table;
  if (!t || !Array.isArray(t.center) || !Array.isArray(t.size)) return;
  polygon(rectCorners(t.center[0], t.center[1], t.size[0], t.size[1], num(t.yaw, 0)));
  ctx.fillStyle = "rgba(196,160,110,0.28)";
  ctx.fill();
  ctx.setLineDash([6, 4]);
  ctx.strokeStyle = "#6b4f2a";
  ctx.lineWidth = 2;
  ctx.stroke();
  ctx.setLineDash([]);
}

// Keep-out areas: red, hatched; the allowed region: green, dashed; the polygon being
// drawn: its corners so far.
function drawRegions() {
  const polys = Array.isArray(state.scene.keep_out) ? state.scene.keep_out : [];
  for (const poly of polys) {
    if (!wellFormedPolygon(poly)) continue;
    polygon(poly);
    ctx.fillStyle = "rgba(200,30,30,0.22)";
    ctx.fill();
    ctx.save();
    ctx.clip();
    ctx.strokeStyle = "rgba(170,20,20,0.55)";
    ctx.lineWidth = 1;
    for (let d = -canvas.height; d < canvas.width; d += 10) {
      ctx.beginPath();
      ctx.moveTo(d, canvas.height);
      ctx.lineTo(d + canvas.height, 0);
      ctx.stroke();
    }
    ctx.restore();
    polygon(poly);
    ctx.strokeStyle = "#a01010";
    ctx.lineWidth = 2;
    ctx.stroke();
  }
  const allowed = state.scene.allowed_region;
  if (wellFormedPolygon(allowed)) {
    polygon(allowed);
    ctx.setLineDash([8, 4]);
    ctx.strokeStyle = "#1a7f37";
    ctx.lineWidth = 2.5;
    ctx.stroke();
    ctx.setLineDash([]);
  }
  const d = state.drawing;
  if (d && d.points.length) {
    ctx.beginPath();
    d.points.forEach(([x, y], i) => {
      const [px, py] = toPx(x, y);
      if (i === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py);
    });
    ctx.strokeStyle = d.kind === "keep_out" ? "#a01010" : "#1a7f37";
    ctx.lineWidth = 2;
    ctx.stroke();
    ctx.fillStyle = ctx.strokeStyle;
    for (const [x, y] of d.points) {
      const [px, py] = toPx(x, y);
      ctx.fillRect(px - 3, py - 3, 6, 6);
    }
  }
}

function wellFormedPolygon(poly) {
  return Array.isArray(poly) && poly.length >= 3 &&
    poly.every((v) => Array.isArray(v) && v.length === 2 && v.every((c) => typeof c === "number" && Number.isFinite(c)));
}

function drawObstacles() {
  state.scene.obstacles.forEach((ob, i) => {
    if (!wellFormedObstacle(ob)) return;
    const sel = i === state.selected;
    polygon(rectCorners(ob.center[0], ob.center[1], ob.size[0], ob.size[1], obstacleYaw(ob)));
    ctx.fillStyle = sel ? "rgba(255,150,40,0.55)" : "rgba(90,90,90,0.55)";
    ctx.fill();
    ctx.strokeStyle = sel ? "#c45500" : "#222";
    ctx.lineWidth = sel ? 2.5 : 1.5;
    ctx.stroke();
    const [px, py] = toPx(ob.center[0], ob.center[1]);
    ctx.fillStyle = "#fff";
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.fillText(String(i + 1), px - 4, py + 4);
    if (sel) {
      const h = handles(ob, ROTATE_OFFSET_M);
      const [rx, ry] = toPx(...h.rotate);
      ctx.beginPath();
      ctx.moveTo(px, py); ctx.lineTo(rx, ry);
      ctx.strokeStyle = "#c45500"; ctx.lineWidth = 1.5; ctx.stroke();
      ctx.beginPath(); ctx.arc(rx, ry, HANDLE_PX, 0, 2 * Math.PI);
      ctx.fillStyle = "#fff"; ctx.fill(); ctx.stroke();
      const [sx, sy] = toPx(...h.resize);
      ctx.fillStyle = "#fff";
      ctx.fillRect(sx - HANDLE_PX, sy - HANDLE_PX, 2 * HANDLE_PX, 2 * HANDLE_PX);
      ctx.strokeRect(sx - HANDLE_PX, sy - HANDLE_PX, 2 * HANDLE_PX, 2 * HANDLE_PX);
    }
  });
}

function drawTarget() {
  const r = num(state.scene.target && state.scene.target.radius, 0.04);
  const [px, py] = toPx(0, 0);
  ctx.beginPath();
  ctx.arc(px, py, Math.max(3, r / metresPerPx()), 0, 2 * Math.PI);
  ctx.fillStyle = "#d62728"; ctx.fill();
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5; ctx.stroke();
}

function drawMarkers() {
  const e = state.estimate;
  if (e) {
    e.candidates.forEach((c, k) => {
      const [px, py] = toPx(c.x, c.y);
      ctx.beginPath(); ctx.arc(px, py, 6, 0, 2 * Math.PI);
      ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.stroke();
      ctx.fillStyle = "#fff"; ctx.font = "10px system-ui, sans-serif";
      ctx.fillText(String(k + 1), px + 7, py - 5);
    });
    if (e.best) {
      const [px, py] = toPx(e.best.x, e.best.y);
      star(px, py, 11);
      ctx.fillStyle = "#ff2d95"; ctx.fill();
      ctx.strokeStyle = "#000"; ctx.lineWidth = 1.5; ctx.stroke();
    }
  }
  const v = state.verified;
  if (v && v.seq === state.editSeq) {
    v.list.forEach((c) => {
      const [px, py] = toPx(c.x, c.y);
      ctx.lineWidth = 3;
      if (c.ers_exact > 0) {
        ctx.strokeStyle = "#2ca02c";
        ctx.beginPath(); ctx.arc(px, py, 10, 0, 2 * Math.PI); ctx.stroke();
      } else {
        ctx.strokeStyle = "#d62728";
        ctx.beginPath();
        ctx.moveTo(px - 8, py - 8); ctx.lineTo(px + 8, py + 8);
        ctx.moveTo(px + 8, py - 8); ctx.lineTo(px - 8, py + 8);
        ctx.stroke();
      }
    });
  }
  if (state.position) {
    const [px, py] = toPx(state.position[0], state.position[1]);
    ctx.fillStyle = "#1f5fbf";
    ctx.fillRect(px - 7, py - 7, 14, 14);
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.strokeRect(px - 7, py - 7, 14, 14);
  }
}

function star(cx, cy, r) {
  ctx.beginPath();
  for (let i = 0; i < 10; i++) {
    const rr = i % 2 === 0 ? r : r * 0.42;
    const a = -Math.PI / 2 + (i * Math.PI) / 5;
    const x = cx + rr * Math.cos(a), y = cy + rr * Math.sin(a);
    if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  }
  ctx.closePath();
}

// --- the banner --------------------------------------------------------------------------
function setBanner(source, message) {
  if (message) state.banners[source] = message; else delete state.banners[source];
  const msgs = Object.values(state.banners);
  const el = $("banner");
  el.hidden = msgs.length === 0;
  el.textContent = msgs.join(" ");
}

function bannerFor(err) {
  if (!(err instanceof ApiError)) return `Unexpected error: ${err}`;
  if (err.status === 429) {
    return `Too many requests: the service asks to wait ${err.retryAfter ?? "a few"} s. ${err.detail}`;
  }
  if (err.status === 503) return `Service unavailable: ${err.detail}`;
  if (err.status === 0) return `Cannot reach the service: ${err.detail}`;
  return `${err.status} ${err.code}: ${err.detail}`;
}

// --- field errors ----------------------------------------------------------------------
const OB_LABELS = { "center.0": "centre x", "center.1": "centre y", "center.2": "centre z", "size.0": "size x", "size.1": "size y", "size.2": "height", yaw: "yaw", quaternion: "orientation" };

function clearFieldErrors() {
  document.querySelectorAll("input.invalid").forEach((el) => {
    el.classList.remove("invalid");
    el.removeAttribute("aria-invalid");
  });
  document.querySelectorAll(".error[data-field], .field-errors, #selected-error, .ob-error").forEach((el) => {
    el.textContent = "";
  });
}

function appendLine(el, text) {
  el.textContent = el.textContent ? `${el.textContent}\n${text}` : text;
  el.style.whiteSpace = "pre-line";
}

function labelOf(input) {
  const l = document.querySelector(`label[for="${input.id}"]`);
  return l ? l.textContent : input.id;
}

function showFieldErrors(errors) {
  clearFieldErrors();
  for (const { field, message } of errors) {
    const m = /^obstacles\.(\d+)(?:\.(.+))?$/.exec(field);
    if (m) {
      const i = Number(m[1]);
      const rest = m[2] || "";
      const item = document.querySelector(`#obstacle-list li[data-index="${i}"] .ob-error`);
      if (item) appendLine(item, rest ? `${OB_LABELS[rest] || rest}: ${message}` : message);
      if (i === state.selected) {
        const input = rest && document.querySelector(`#obstacle-fields input[data-key="${rest}"]`);
        if (input) {
          input.classList.add("invalid");
          input.setAttribute("aria-invalid", "true");
          appendLine($("ob-errors"), `${labelOf(input)}: ${message}`);
        } else {
          appendLine($("selected-error"), rest ? `${rest}: ${message}` : message);
        }
      }
      continue;
    }
    const input = document.querySelector(`input[data-field="${field}"]`)
      || (field === "grid.ny" ? $("grid-n") : null);
    if (input) {
      input.classList.add("invalid");
      input.setAttribute("aria-invalid", "true");
      const group = input.closest("fieldset").querySelector(`.field-errors[data-field-group="${field.split(".")[0]}"]`)
        || input.closest("fieldset").querySelector(".field-errors");
      appendLine(group || $("load-error"), `${labelOf(input)}: ${message}`);
      continue;
    }
    const exact = document.querySelector(`.error[data-field="${field}"]`);
    if (exact) { appendLine(exact, message); continue; }
    const group = document.querySelector(`.field-errors[data-field-group="${field.split(".")[0]}"]`);
    if (group) { appendLine(group, `${field}: ${message}`); continue; }
    appendLine(document.querySelector('.error[data-field="(body)"]'), `${field}: ${message}`);
  }
}

// --- requests --------------------------------------------------------------------------
function gridCells() {
  return state.scene.grid.nx;
}

function estimateBody(extra = {}) {
  const body = { ...structuredClone(state.scene), top_k: 5, ...extra };
  if (state.position) body.current_position = [...state.position];
  return body;
}

// Called after every edit: the latest scene is estimated as soon as no request is in
// flight (edits made meanwhile are coalesced; only the latest answer is drawn as current).
function edit() {
  state.editSeq += 1;
  state.editTimes.set(state.editSeq, performance.now());
  for (const k of state.editTimes.keys()) if (k < state.editSeq - 50) state.editTimes.delete(k);
  draw();
  requestEstimate();
}

async function requestEstimate() {
  if (state.inFlight) { state.pending = true; return; }
  const local = localProblems();
  if (local.length) {
    state.lastError = new ApiError(422, { error: "invalid_request", detail: "fix the marked fields", errors: local });
    showFieldErrors(local);
    draw();
    return;
  }
  state.inFlight = true;
  state.pending = false;
  const seq = state.editSeq;
  const grid = structuredClone(state.scene.grid);
  try {
    const { body } = await api("POST", "/v1/estimate", { json: estimateBody() });
    state.estimate = body;
    state.estimateSeq = seq;
    state.estimateGrid = grid;
    if (seq === state.editSeq) {
      state.lastError = null;
      state.fieldErrors = [];
      clearFieldErrors();
    }
    setBanner("estimate", null);
    showEstimate(body);
    draw();
    if (seq === state.editSeq) {
      const ms = performance.now() - state.editTimes.get(seq);
      state.lastRoundTripMs = ms;
      state.roundTrips.push(ms);
      if (state.roundTrips.length > 200) state.roundTrips.shift();
      $("round-trip").textContent = ms.toFixed(1);
    }
  } catch (err) {
    if (seq === state.editSeq) {
      state.lastError = err;
      if (err instanceof ApiError && err.status === 422) {
        state.fieldErrors = err.fields;
        showFieldErrors(err.fields.length ? err.fields : [{ field: "(body)", message: err.detail }]);
        setBanner("estimate", null);
      } else {
        setBanner("estimate", bannerFor(err));
      }
      draw();
    }
  } finally {
    state.inFlight = false;
    if (state.pending || seq !== state.editSeq) requestEstimate();
  }
}

// Problems the API cannot be asked about (JSON has no NaN): empty or non-numeric fields.
function localProblems() {
  const out = [];
  document.querySelectorAll("input[type=number]").forEach((el) => {
    if (el.dataset.bad) {
      const f = el.dataset.field || (el.dataset.key ? `obstacles.${state.selected}.${el.dataset.key}` : el.id);
      out.push({ field: f, message: "enter a number" });
    }
  });
  return out;
}

function showEstimate(e) {
  $("best").textContent = e.best
    ? `x ${e.best.x.toFixed(3)} m, y ${e.best.y.toFixed(3)} m, ERS ${e.best.ers.toFixed(3)}${e.best.verified ? `, exact ${Number(e.best.ers_exact).toFixed(3)}` : ""}`
    : "none (no cell has ERS above 0)";
  $("model-version").textContent = e.model_version ?? "-";
  $("elapsed").textContent = e.elapsed_ms.toFixed(1);
  const ul = $("warnings");
  ul.replaceChildren(...(e.warnings || []).map((w) => {
    const li = document.createElement("li");
    li.textContent = w;
    return li;
  }));
}

// --- the form ----------------------------------------------------------------------------
function renderObstacleList() {
  const ol = $("obstacle-list");
  ol.replaceChildren(...state.scene.obstacles.map((ob, i) => {
    const li = document.createElement("li");
    li.dataset.index = String(i);
    if (i === state.selected) li.classList.add("selected");
    const b = document.createElement("button");
    b.type = "button";
    const c = wellFormedObstacle(ob) ? ob.center : [NaN, NaN];
    b.textContent = `obstacle ${i + 1} at (${c[0].toFixed(2)}, ${c[1].toFixed(2)}) m`;
    b.addEventListener("click", () => select(i));
    const err = document.createElement("span");
    err.className = "error ob-error";
    li.append(b, err);
    return li;
  }));
}

function renderSelected() {
  const fs = $("obstacle-fields");
  const ob = state.scene.obstacles[state.selected];
  fs.disabled = !ob;
  $("selected-name").textContent = ob ? String(state.selected + 1) : "(none)";
  const set = (id, v) => {
    const el = $(id);
    el.value = ob && Number.isFinite(v) ? String(round3(v)) : "";
    delete el.dataset.bad;
  };
  set("ob-x", ob && ob.center[0]);
  set("ob-y", ob && ob.center[1]);
  set("ob-sx", ob && ob.size[0]);
  set("ob-sy", ob && ob.size[1]);
  set("ob-h", ob && ob.size[2]);
  const yawEl = $("ob-yaw");
  yawEl.value = ob ? String(Math.round(((obstacleYaw(ob) * 180) / Math.PI) * 10) / 10) : "";
}

function renderTable() {
  const t = state.scene.table;
  $("table-on").checked = !!t;
  for (const [id, v] of [["tb-x", t && t.center[0]], ["tb-y", t && t.center[1]], ["tb-sx", t && t.size[0]], ["tb-sy", t && t.size[1]]]) {
    $(id).value = t ? String(v) : "";
    $(id).disabled = !t;
  }
}

function renderAll() {
  renderObstacleList();
  renderSelected();
  renderTable();
  renderRegions();
  $("grid-n").value = String(state.scene.grid.nx);
  $("pos-x").value = state.position ? String(round3(state.position[0])) : "";
  $("pos-y").value = state.position ? String(round3(state.position[1])) : "";
}

function select(i) {
  state.selected = i;
  renderObstacleList();
  renderSelected();
  if (state.fieldErrors.length) showFieldErrors(state.fieldErrors);
  draw();
}

function readNumber(el) {
  const raw = el.value.trim();
  const v = raw === "" ? NaN : Number(raw);
  if (!Number.isFinite(v)) {
    el.dataset.bad = "1";
    return null;
  }
  delete el.dataset.bad;
  return v;
}

function onObstacleField(ev) {
  const el = ev.target;
  const ob = state.scene.obstacles[state.selected];
  if (!ob) return;
  const v = readNumber(el);
  if (v !== null) {
    const key = el.dataset.key;
    if (key === "yaw") {
      ob.yaw = (v * Math.PI) / 180;
      delete ob.quaternion;
    } else {
      const [arr, idx] = key.split(".");
      if (key === "size.2") {
        // keep the bottom where it is: the obstacle grows upwards
        const bottom = ob.center[2] - ob.size[2] / 2;
        ob.size[2] = v;
        ob.center[2] = round3(bottom + v / 2);
      } else {
        ob[arr][Number(idx)] = v;
      }
    }
    renderObstacleList();
  }
  edit();
}

function onTableField() {
  const t = state.scene.table;
  if (t) {
    const vals = ["tb-x", "tb-y", "tb-sx", "tb-sy"].map((id) => readNumber($(id)));
    if (vals[0] !== null) t.center[0] = vals[0];
    if (vals[1] !== null) t.center[1] = vals[1];
    if (vals[2] !== null) t.size[0] = vals[2];
    if (vals[3] !== null) t.size[1] = vals[3];
  }
  edit();
}

function onPositionField() {
  const ex = $("pos-x"), ey = $("pos-y");
  if (ex.value.trim() === "" && ey.value.trim() === "") {
    delete ex.dataset.bad; delete ey.dataset.bad;
    state.position = null;
  } else {
    const x = readNumber(ex), y = readNumber(ey);
    if (x !== null && y !== null) state.position = [x, y];
  }
  edit();
}

function onGridField() {
  const v = readNumber($("grid-n"));
  if (v !== null) {
    state.scene.grid.nx = v;
    state.scene.grid.ny = v;
  }
  edit();
}

function addObstacle() {
  const ob = { center: [0.35, -0.35, 0.1], size: [0.15, 0.15, 0.2], yaw: 0 };
  state.scene.obstacles.push(ob);
  state.selected = state.scene.obstacles.length - 1;
  renderAll();
  edit();
}

function deleteSelected() {
  if (!state.scene.obstacles[state.selected]) return;
  state.scene.obstacles.splice(state.selected, 1);
  state.selected = Math.min(state.selected, state.scene.obstacles.length - 1);
  renderAll();
  edit();
}

// --- canvas interaction ----------------------------------------------------------------
let drag = null;

function eventWorld(ev) {
  const r = canvas.getBoundingClientRect();
  const px = ((ev.clientX - r.left) / r.width) * canvas.width;
  const py = ((ev.clientY - r.top) / r.height) * canvas.height;
  return [toWorld(px, py), [px, py]];
}

canvas.addEventListener("pointerdown", (ev) => {
  canvas.focus();
  const [[x, y], [px, py]] = eventWorld(ev);
  if (state.drawing) {
    if (state.drawing.points.length < MAX_POLYGON_VERTICES) state.drawing.points.push([round3(x), round3(y)]);
    renderRegions();
    draw();
    return;
  }
  if (ev.shiftKey) {
    state.position = [round3(x), round3(y)];
    renderAll();
    edit();
    return;
  }
  const ob = state.scene.obstacles[state.selected];
  if (ob && wellFormedObstacle(ob)) {
    const h = handles(ob, ROTATE_OFFSET_M);
    const near = (p) => {
      const [hx, hy] = toPx(...p);
      return Math.hypot(hx - px, hy - py) <= HANDLE_PX + 3;
    };
    if (near(h.rotate)) drag = { mode: "rotate", i: state.selected };
    else if (near(h.resize)) drag = { mode: "resize", i: state.selected };
  }
  if (!drag) {
    for (let i = state.scene.obstacles.length - 1; i >= 0; i--) {
      const o = state.scene.obstacles[i];
      if (wellFormedObstacle(o) && insideObstacle(o, x, y)) {
        drag = { mode: "move", i, dx: o.center[0] - x, dy: o.center[1] - y };
        if (i !== state.selected) select(i);
        break;
      }
    }
  }
  if (drag) canvas.setPointerCapture(ev.pointerId);
});

canvas.addEventListener("pointermove", (ev) => {
  if (!drag) return;
  const [[x, y]] = eventWorld(ev);
  const ob = state.scene.obstacles[drag.i];
  if (!ob) return;
  if (drag.mode === "move") {
    ob.center[0] = round3(x + drag.dx);
    ob.center[1] = round3(y + drag.dy);
  } else if (drag.mode === "rotate") {
    ob.yaw = Math.round(Math.atan2(y - ob.center[1], x - ob.center[0]) * 1000) / 1000;
    delete ob.quaternion;
  } else {
    const [u, v] = toLocal(ob, x, y);
    ob.size[0] = round3(Math.max(MIN_DRAG_SIZE_M, 2 * Math.abs(u)));
    ob.size[1] = round3(Math.max(MIN_DRAG_SIZE_M, 2 * Math.abs(v)));
  }
  renderSelected();
  renderObstacleList();
  edit();
});

const endDrag = () => { drag = null; };
canvas.addEventListener("pointerup", endDrag);
canvas.addEventListener("pointercancel", endDrag);

canvas.addEventListener("keydown", (ev) => {
  const ob = state.scene.obstacles[state.selected];
  if (ev.key === "n" || ev.key === "N") {
    if (state.scene.obstacles.length) select((state.selected + 1) % state.scene.obstacles.length);
    ev.preventDefault();
    return;
  }
  if (!ob) return;
  const step = ev.shiftKey ? 0.1 : 0.01;
  const moves = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
  if (moves[ev.key]) {
    ob.center[0] = round3(ob.center[0] + moves[ev.key][0]);
    ob.center[1] = round3(ob.center[1] + moves[ev.key][1]);
  } else if (ev.key === "[" || ev.key === "]") {
    ob.yaw = round3(obstacleYaw(ob) + (ev.key === "]" ? 1 : -1) * (5 * Math.PI) / 180);
    delete ob.quaternion;
  } else if (ev.key === "Delete" || ev.key === "Backspace") {
    ev.preventDefault();
    deleteSelected();
    return;
  } else {
    return;
  }
  ev.preventDefault();
  renderSelected();
  renderObstacleList();
  edit();
});

// --- keep-out areas and the allowed region ---------------------------------------------
function renderRegions() {
  const d = state.drawing;
  $("finish-region").disabled = !d || d.points.length < 3;
  $("cancel-region").disabled = !d;
  $("draw-keep-out").disabled = Boolean(d);
  $("draw-allowed").disabled = Boolean(d);
  const n = Array.isArray(state.scene.keep_out) ? state.scene.keep_out.length : 0;
  const allowed = state.scene.allowed_region ? "an allowed region" : "no allowed region";
  $("region-status").textContent = d
    ? `drawing ${d.kind === "keep_out" ? "a keep-out area" : "the allowed region"}: ${d.points.length} corner(s); click the map to add one`
    : `${n} keep-out area(s), ${allowed}`;
  canvas.classList.toggle("drawing", Boolean(d));
}

function startRegion(kind) {
  state.drawing = { kind, points: [] };
  renderRegions();
  draw();
  canvas.focus();
}

$("draw-keep-out").addEventListener("click", () => startRegion("keep_out"));
$("draw-allowed").addEventListener("click", () => startRegion("allowed_region"));
$("cancel-region").addEventListener("click", () => {
  state.drawing = null;
  renderRegions();
  draw();
});
$("finish-region").addEventListener("click", () => {
  const d = state.drawing;
  if (!d || d.points.length < 3) return;
  if (d.kind === "keep_out") state.scene.keep_out = [...(state.scene.keep_out || []), d.points];
  else state.scene.allowed_region = d.points;
  state.drawing = null;
  renderRegions();
  edit();
});
$("clear-regions").addEventListener("click", () => {
  delete state.scene.keep_out;
  delete state.scene.allowed_region;
  state.drawing = null;
  renderRegions();
  edit();
});

// --- load and save ---------------------------------------------------------------------
function adoptScene(doc) {
  if (doc === null || typeof doc !== "object" || Array.isArray(doc)) throw new Error("a scene is a JSON object");
  const obstacles = doc.obstacles ?? [];
  if (!Array.isArray(obstacles)) throw new Error("`obstacles` must be a list");
  obstacles.forEach((ob, i) => {
    if (!wellFormedObstacle(ob)) throw new Error(`obstacles.${i}: needs \`center\` [x, y, z] and \`size\` [sx, sy, sz] in metres`);
  });
  const t = doc.table;
  if (t != null && !(Array.isArray(t.center) && Array.isArray(t.size))) throw new Error("`table` needs `center` [x, y] and `size` [sx, sy] in metres");
  const scene = structuredClone(doc);
  scene.obstacles = obstacles;
  scene.grid = { ...DEFAULT_SCENE.grid, ...(doc.grid || {}) };
  state.scene = scene;
  state.selected = scene.obstacles.length ? 0 : -1;
  state.verified = null;
  state.drawing = null;
}

$("load-file").addEventListener("change", async (ev) => {
  const file = ev.target.files && ev.target.files[0];
  $("load-error").textContent = "";
  if (!file) return;
  try {
    adoptScene(JSON.parse(await file.text()));
  } catch (err) {
    $("load-error").textContent = `${file.name} was not loaded: ${err.message}`;
    return;
  } finally {
    ev.target.value = "";
  }
  renderAll();
  edit();
});

$("save-scene").addEventListener("click", () => {
  const text = JSON.stringify(state.scene, null, 1);
  const url = URL.createObjectURL(new Blob([text], { type: "application/json" }));
  const a = document.createElement("a");
  a.href = url;
  a.download = "scene.json";
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
});

// --- verify ----------------------------------------------------------------------------
$("verify").addEventListener("click", async () => {
  const k = readNumber($("verify-k"));
  const out = $("verify-result");
  if (k === null) { showFieldErrors([{ field: "verify.top_k", message: "enter a number" }]); return; }
  const seq = state.editSeq;
  $("verify").disabled = true;
  out.textContent = `planning the best ${k} candidates exactly...`;
  try {
    const { body } = await api("POST", "/v1/estimate", { json: estimateBody({ verify: { top_k: k } }) });
    const list = body.verified || [];
    state.verified = { seq, list };
    const tbl = document.createElement("table");
    tbl.innerHTML = "<caption>Exactly planned candidates</caption><thead><tr><th scope=col>x (m)</th><th scope=col>y (m)</th><th scope=col>estimated</th><th scope=col>exact ERS</th><th scope=col>directions</th></tr></thead>";
    const tb = document.createElement("tbody");
    for (const c of list) {
      const tr = document.createElement("tr");
      for (const v of [c.x.toFixed(3), c.y.toFixed(3), c.ers_estimate.toFixed(3), c.ers_exact.toFixed(3), `${c.cdgt} of 17`]) {
        const td = document.createElement("td");
        td.textContent = v;
        tr.append(td);
      }
      tb.append(tr);
    }
    tbl.append(tb);
    const best = body.best;
    const p = document.createElement("p");
    p.textContent = best && best.verified
      ? `Verified best: x ${best.x.toFixed(3)} m, y ${best.y.toFixed(3)} m, exact ERS ${Number(best.ers_exact).toFixed(3)}`
      : "No candidate could be verified reachable.";
    out.replaceChildren(p, tbl);
    if (seq !== state.editSeq) out.prepend("(for an earlier version of the scene) ");
    draw();
  } catch (err) {
    out.textContent = "";
    if (err instanceof ApiError && err.status === 422) showFieldErrors(err.fields);
    else out.textContent = bannerFor(err);
  } finally {
    $("verify").disabled = false;
  }
});

// --- exact labelling ---------------------------------------------------------------------
function sleep(ms) { return new Promise((r) => setTimeout(r, ms)); }

function drawSmall(canvasEl, values, colour) {
  const c = canvasEl.getContext("2d");
  c.imageSmoothingEnabled = false;
  c.clearRect(0, 0, canvasEl.width, canvasEl.height);
  c.drawImage(gridImage(values, colour), 0, 0, canvasEl.width, canvasEl.height);
}

export function averageRelevantError(est, act) {
  let sum = 0, n = 0;
  for (let j = 0; j < act.length; j++) {
    for (let i = 0; i < act[j].length; i++) {
      if (est[j][i] > 0 || act[j][i] > 0) { sum += Math.abs(est[j][i] - act[j][i]); n += 1; }
    }
  }
  return { are: n ? sum / n : 0, relevant: n };
}

$("label").addEventListener("click", async () => {
  const n = readNumber($("label-n"));
  const errEl = $("label-error");
  errEl.textContent = "";
  if (n === null) { errEl.textContent = "label cells per side: enter a number"; return; }
  const scene = structuredClone(state.scene);
  scene.grid = { ...scene.grid, nx: n, ny: n };
  $("label").disabled = true;
  $("label-result").hidden = true;
  const prog = $("label-progress");
  const t0 = performance.now();
  state.label = { id: null, status: "posting", progress: null, are: null };
  try {
    const { body } = await api("POST", "/v1/labels", { json: scene });
    state.label.id = body.id;
    prog.hidden = false;
    let st;
    for (;;) {
      st = (await api("GET", `/v1/labels/${encodeURIComponent(body.id)}`)).body;
      state.label.status = st.status;
      state.label.progress = st.progress;
      const secs = ((performance.now() - t0) / 1000).toFixed(1);
      $("label-bar").value = st.progress.fraction;
      $("label-text").textContent = `${st.status}: ${st.progress.cells_done} of ${st.progress.cells_total} cells, ${secs} s`;
      if (st.status === "finished" || st.status === "failed") break;
      await sleep(POLL_MS);
    }
    if (st.status === "failed") throw new Error(st.error || "labelling failed");
    const exact = st.result;
    const est = (await api("POST", "/v1/estimate", { json: { ...scene, top_k: 1 } })).body;
    const { are, relevant } = averageRelevantError(est.ers, exact.ers);
    state.label.are = are;
    $("label-are").textContent = `${are.toFixed(4)} over ${relevant} cells (model ${est.model_version})`;
    drawSmall($("cmp-est"), est.ers, viridis);
    drawSmall($("cmp-exact"), exact.ers, viridis);
    const diff = est.ers.map((row, j) => row.map((v, i) => v - exact.ers[j][i]));
    drawSmall($("cmp-diff"), diff, (d) => diverging(d / 0.5));
    $("label-result").hidden = false;
  } catch (err) {
    state.label.status = "error";
    if (err instanceof ApiError && err.status === 422) {
      errEl.textContent = err.fields.map((f) => `${f.field}: ${f.message}`).join("\n") || err.detail;
    } else {
      errEl.textContent = err instanceof ApiError ? bannerFor(err) : String(err.message || err);
    }
  } finally {
    $("label").disabled = false;
  }
});

// --- admin -----------------------------------------------------------------------------
async function useToken(token) {
  const errEl = $("admin-error");
  errEl.textContent = "";
  try {
    await api("GET", "/v1/admin/check", { adminToken: token });
  } catch (err) {
    errEl.textContent = err instanceof ApiError ? `${err.status}: ${err.detail}` : String(err);
    $("admin-panel").hidden = true;
    state.adminToken = null;
    sessionStorage.removeItem(TOKEN_KEY);
    return;
  }
  state.adminToken = token;
  sessionStorage.setItem(TOKEN_KEY, token);
  $("admin-panel").hidden = false;
  await loadModels();
}

async function loadModels() {
  const tb = document.querySelector("#models tbody");
  try {
    const { body } = await api("GET", "/v1/models");
    tb.replaceChildren(...body.models.map((m) => {
      const tr = document.createElement("tr");
      const metrics = (m.fields && m.fields.metrics) || {};
      const cells = [m.version, m.created.slice(0, 19).replace("T", " "),
        typeof metrics.mean_are === "number" ? metrics.mean_are.toFixed(4) : "-",
        typeof metrics.type3_rate === "number" ? `${(metrics.type3_rate * 100).toFixed(2)} %` : "-"];
      for (const v of cells) {
        const td = document.createElement("td");
        td.textContent = v;
        tr.append(td);
      }
      const td = document.createElement("td");
      if (m.active) {
        td.textContent = "active";
      } else {
        const b = document.createElement("button");
        b.type = "button";
        b.textContent = "Activate";
        b.setAttribute("aria-label", `activate ${m.version}`);
        b.addEventListener("click", () => adminAction("POST", `/v1/admin/models/${encodeURIComponent(m.version)}/activate`));
        td.append(b);
      }
      tr.append(td);
      return tr;
    }));
  } catch (err) {
    $("admin-error").textContent = bannerFor(err);
  }
}

async function adminAction(method, path) {
  const errEl = $("admin-error");
  errEl.textContent = "";
  try {
    const { body } = await api(method, path, { adminToken: state.adminToken });
    $("retrain-status").textContent = `active model: ${body.version}`;
    await loadModels();
    edit(); // the map is re-estimated with the new model
  } catch (err) {
    errEl.textContent = err instanceof ApiError ? `${err.status}: ${err.detail}` : String(err);
  }
}

$("admin-form").addEventListener("submit", (ev) => {
  ev.preventDefault(); // the token never goes into a URL
  useToken($("admin-token").value);
});
$("admin-forget").addEventListener("click", () => {
  sessionStorage.removeItem(TOKEN_KEY);
  state.adminToken = null;
  $("admin-token").value = "";
  $("admin-panel").hidden = true;
  $("admin-error").textContent = "";
});
$("rollback").addEventListener("click", () => adminAction("POST", "/v1/admin/models/rollback"));
$("retrain").addEventListener("click", async () => {
  const out = $("retrain-status");
  $("admin-error").textContent = "";
  $("retrain").disabled = true;
  try {
    const { body } = await api("POST", "/v1/admin/retrain", { adminToken: state.adminToken, json: {} });
    for (;;) {
      const job = (await api("GET", `/v1/jobs/${encodeURIComponent(body.id)}`)).body;
      out.textContent = `retraining: ${job.status}${job.progress ? `, ${job.progress}` : ""}`;
      if (job.status === "finished" || job.status === "failed") {
        if (job.status === "failed") out.textContent = `retraining failed: ${job.error}`;
        else {
          const r = job.result || {};
          const are = r.metrics && typeof r.metrics.mean_are === "number" ? `, ARE ${r.metrics.mean_are.toFixed(4)}` : "";
          out.textContent = `retrained: ${r.version}${are}, ${r.activated ? "activated" : "not activated"} (${r.reason}), ${r.seconds} s`;
        }
        break;
      }
      await sleep(1000);
    }
    await loadModels();
    edit();
  } catch (err) {
    $("admin-error").textContent = err instanceof ApiError ? `${err.status}: ${err.detail}` : String(err);
  } finally {
    $("retrain").disabled = false;
  }
});

// --- readiness (the banner) ------------------------------------------------------------
async function pollReady() {
  let msg = null;
  try {
    const r = await fetch("/readyz", { cache: "no-store" });
    const body = await r.json();
    if (!r.ok) {
      const parts = [];
      const c = body.checks || {};
      if (c.redis && !c.redis.startsWith("ok")) parts.push(`The job queue (Redis) is unreachable: exact labelling and retraining are unavailable until it is back (${c.redis}).`);
      if (c.model && !c.model.startsWith("ok")) parts.push(`No model is active: estimates are unavailable (${c.model}).`);
      msg = parts.join(" ") || "The service is not ready.";
    }
  } catch {
    msg = "Cannot reach the service: is `ers serve` running?";
  }
  setBanner("ready", msg);
  setTimeout(pollReady, 2000);
}

// --- wiring ----------------------------------------------------------------------------
document.querySelectorAll("#obstacle-fields input").forEach((el) => el.addEventListener("input", onObstacleField));
["tb-x", "tb-y", "tb-sx", "tb-sy"].forEach((id) => $(id).addEventListener("input", onTableField));
["pos-x", "pos-y"].forEach((id) => $(id).addEventListener("input", onPositionField));
$("grid-n").addEventListener("input", onGridField);
$("table-on").addEventListener("change", () => {
  state.scene.table = $("table-on").checked ? { center: [0, 0.45], size: [2, 1] } : null;
  if (!state.scene.table) delete state.scene.table;
  renderTable();
  edit();
});
$("clear-position").addEventListener("click", () => { state.position = null; renderAll(); edit(); });
document.querySelectorAll('input[name="show"]').forEach((el) => el.addEventListener("change", () => {
  state.show = document.querySelector('input[name="show"]:checked').value;
  drawLegend($("legend-canvas"), viridis);
  draw();
}));
$("add-obstacle").addEventListener("click", addObstacle);
$("delete-obstacle").addEventListener("click", deleteSelected);

// For the browser tests and for anyone at the console: the state, and where a scene
// point is on the screen.
window.ersPage = {
  state,
  toClient(x, y) {
    const [px, py] = toPx(x, y);
    const r = canvas.getBoundingClientRect();
    return { x: r.left + (px / canvas.width) * r.width, y: r.top + (py / canvas.height) * r.height };
  },
  averageRelevantError,
  estimateBody,
};

drawLegend($("legend-canvas"), viridis);
renderAll();
edit();
pollReady();
const saved = sessionStorage.getItem(TOKEN_KEY);
if (saved) { $("admin-token").value = saved; useToken(saved); }
