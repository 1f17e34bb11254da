// soccer-host dashboard: plain JS + canvas, no build step.
// Data: WebSocket /api/ws/telemetry (<= 30 Hz), REST for goals, e-stop, health.
"use strict";

const STATE_COLOURS = {
  idle: "#c9d1d9", tracking: "#39c5ff", holding: "#b392f0", stale: "#f0b429", estop: "#ff4d4f",
  blocked: "#ff7b72",
};
const AVOID_COLOUR = "#ffa657";  // reference shaped round another robot
const TRAIL_POINTS = 240;       // reference / measured points kept per robot
const CHART_SECONDS = 20;

const dash = {
  field: { x_min: -1, x_max: 3, y_min: -0.6, y_max: 2.6, robot_radius: 0.0375, controllers: [] },
  robots: new Map(),    // id -> latest compact telemetry
  info: new Map(),      // id -> REST summary (goal from the store, link quality)
  trails: new Map(),    // id -> {ref: [[x,y]], meas: [[x,y]]}
  series: new Map(),    // id -> [[t, tracking_error, delay]]
  ball: null, estop: false, selected: null, frames: 0, drawnRobots: 0, clockOffset: 0,
  drag: null, ws: null, health: null,
};
window.dash = dash;

const $ = (id) => document.getElementById(id);
const canvas = $("field"), ctx = canvas.getContext("2d");
const chart = $("chart"), cctx = chart.getContext("2d");

// ---------- geometry: field metres <-> canvas pixels ----------
let view = { s: 100, ox: 0, oy: 0 };
function layout() {
  const dpr = window.devicePixelRatio || 1;
  const r = canvas.getBoundingClientRect();
  canvas.width = Math.round(r.width * dpr); canvas.height = Math.round(r.height * dpr);
  const f = dash.field, pad = 28 * dpr;
  const s = Math.min((canvas.width - 2 * pad) / (f.x_max - f.x_min),
                     (canvas.height - 2 * pad) / (f.y_max - f.y_min));
  view = { s, dpr,
    ox: (canvas.width - s * (f.x_max - f.x_min)) / 2 - s * f.x_min,
    oy: (canvas.height + s * (f.y_max - f.y_min)) / 2 + s * f.y_min };
  const cr = chart.getBoundingClientRect();
  chart.width = Math.round(cr.width * dpr); chart.height = Math.round(170 * dpr);
}
function toPx(x, y) { return [view.ox + view.s * x, view.oy - view.s * y]; }
function toField(px, py) { return [(px - view.ox) / view.s, (view.oy - py) / view.s]; }
// CSS pixels relative to the canvas, for tests and pointer events
dash.fieldToClient = (x, y) => {
  const [px, py] = toPx(x, y), r = canvas.getBoundingClientRect();
  return [r.left + px / view.dpr, r.top + py / view.dpr];
};
function eventField(ev) {
  const r = canvas.getBoundingClientRect();
  return toField((ev.clientX - r.left) * view.dpr, (ev.clientY - r.top) * view.dpr);
}

// ---------- REST helpers ----------
function headers() {
  const h = { "Content-Type": "application/json" };
  const tok = localStorage.getItem("soccer_token");
  if (tok) h.Authorization = "Bearer " + tok;
  return h;
}
async function api(method, path, body) {
  const res = await fetch(path, { method, headers: headers(),
    body: body === undefined ? undefined : JSON.stringify(body) });
  let data = null;
  try { data = res.status === 204 ? null : await res.json(); } catch (e) { data = null; }
  if (!res.ok) {
    let why = data && data.detail;
    if (Array.isArray(why)) why = why.map((d) => `${(d.loc || []).slice(1).join(".")}: ${d.msg}`).join("; ");
    if (res.status === 401) why = "unauthorised: set the API token (panel on the right)";
    throw new Error(why || `${method} ${path}: HTTP ${res.status}`);
  }
  return data;
}
let toastTimer = null;
function toast(text, err) {
  const t = $("toast"); t.textContent = text; t.className = "toast show" + (err ? " err" : "");
  clearTimeout(toastTimer); toastTimer = setTimeout(() => { t.className = "toast"; }, 2500);
}

// ---------- telemetry stream ----------
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/ws/telemetry`);
  dash.ws = ws;
  ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "conn on"; };
  ws.onclose = () => {
    $("conn").textContent = "offline"; $("conn").className = "conn off";
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    dash.frames += 1;
    dash.clockOffset = msg.t - Date.now() / 1000;  // server wall clock minus ours, s
    dash.ball = msg.ball; dash.unidentified = msg.unidentified || []; setEstop(msg.estop);
    for (const r of msg.robots) ingest(r);
  };
}
function ingest(r) {
  dash.robots.set(r.id, r);
  if (dash.selected === null) dash.selected = r.id;
  let tr = dash.trails.get(r.id);
  if (!tr) { tr = { ref: [], meas: [] }; dash.trails.set(r.id, tr); }
  if (r.reference) push(tr.ref, [r.reference[0], r.reference[1]], TRAIL_POINTS);
  if (r.measured) push(tr.meas, [r.measured[0], r.measured[1]], TRAIL_POINTS);
  if (r.state === "idle" || r.state === "holding") tr.ref.length = Math.min(tr.ref.length, 2);
  let s = dash.series.get(r.id);
  if (!s) { s = []; dash.series.set(r.id, s); }
  s.push([r.t, r.tracking_error, r.delay]);
  while (s.length && s[0][0] < r.t - CHART_SECONDS) s.shift();
}
function push(arr, p, n) {
  const last = arr[arr.length - 1];
  if (last && Math.hypot(last[0] - p[0], last[1] - p[1]) < 0.003) return;
  arr.push(p); if (arr.length > n) arr.shift();
}

// ---------- drawing ----------
function drawField() {
  const f = dash.field, s = view.s, d = view.dpr;
  ctx.fillStyle = "#0b2e1a"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const [x0, y0] = toPx(f.x_min, f.y_max), w = s * (f.x_max - f.x_min), h = s * (f.y_max - f.y_min);
  // mowing stripes
  const stripes = 10;
  for (let i = 0; i < stripes; i++) {
    ctx.fillStyle = i % 2 ? "#17603a" : "#1a6a40";
    ctx.fillRect(x0 + (i * w) / stripes, y0, w / stripes + 1, h);
  }
  // 0.5 m grid
  ctx.strokeStyle = "#ffffff14"; ctx.lineWidth = 1 * d; ctx.beginPath();
  for (let x = Math.ceil(f.x_min * 2) / 2; x <= f.x_max; x += 0.5) {
    const [px] = toPx(x, 0); ctx.moveTo(px, y0); ctx.lineTo(px, y0 + h);
  }
  for (let y = Math.ceil(f.y_min * 2) / 2; y <= f.y_max; y += 0.5) {
    const [, py] = toPx(0, y); ctx.moveTo(x0, py); ctx.lineTo(x0 + w, py);
  }
  ctx.stroke();
  // lines: boundary, halfway, centre circle, goal areas
  ctx.strokeStyle = "#ffffffd0"; ctx.lineWidth = 2 * d;
  ctx.strokeRect(x0, y0, w, h);
  const cx = (f.x_min + f.x_max) / 2, cy = (f.y_min + f.y_max) / 2;
  const [pcx, pcy] = toPx(cx, cy);
  ctx.beginPath(); ctx.moveTo(pcx, y0); ctx.lineTo(pcx, y0 + h); ctx.stroke();
  ctx.beginPath(); ctx.arc(pcx, pcy, 0.4 * s, 0, 2 * Math.PI); ctx.stroke();
  for (const side of [f.x_min, f.x_max]) {
    const dir = side === f.x_min ? 1 : -1, [gx, gy] = toPx(side, cy + 0.5);
    ctx.strokeRect(dir > 0 ? gx : gx - 0.35 * s, gy, 0.35 * s, 1.0 * s);
  }
  // axes labels
  ctx.fillStyle = "#ffffff80"; ctx.font = `${11 * d}px system-ui`;
  for (let x = Math.ceil(f.x_min); x <= f.x_max; x += 1) {
    const [px, py] = toPx(x, f.y_min); ctx.fillText(`${x} m`, px + 3 * d, py - 4 * d);
  }
  const [ox, oy] = toPx(0, 0);
  ctx.strokeStyle = "#ffffff55"; ctx.lineWidth = 1.5 * d; ctx.beginPath();
  ctx.moveTo(ox - 6 * d, oy); ctx.lineTo(ox + 6 * d, oy); ctx.moveTo(ox, oy - 6 * d); ctx.lineTo(ox, oy + 6 * d);
  ctx.stroke();
}
function polyline(pts, colour, width, dash_) {
  if (pts.length < 2) return;
  ctx.strokeStyle = colour; ctx.lineWidth = width * view.dpr; ctx.setLineDash(dash_ || []);
  ctx.beginPath();
  pts.forEach((p, i) => { const [x, y] = toPx(p[0], p[1]); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  ctx.stroke(); ctx.setLineDash([]);
}
function arrow(x, y, theta, len, colour, width) {
  const [px, py] = toPx(x, y), d = view.dpr;
  const ex = px + len * Math.cos(theta), ey = py - len * Math.sin(theta);
  ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = width * d;
  ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(ex, ey); ctx.stroke();
  const a = 0.5, hl = 7 * d;
  ctx.beginPath(); ctx.moveTo(ex, ey);
  ctx.lineTo(ex - hl * Math.cos(theta - a), ey + hl * Math.sin(theta - a));
  ctx.lineTo(ex - hl * Math.cos(theta + a), ey + hl * Math.sin(theta + a));
  ctx.closePath(); ctx.fill();
}
function goalOf(id) {
  const info = dash.info.get(id), r = dash.robots.get(id);
  if (info && info.goal) return [info.goal.x, info.goal.y, info.goal.theta];
  return r && r.goal ? r.goal : null;
}
function drawGoal(id, sel) {
  const g = goalOf(id); if (!g) return;
  const [px, py] = toPx(g[0], g[1]), d = view.dpr, stored = (dash.info.get(id) || {}).goal;
  ctx.setLineDash(stored && stored.armed === false ? [3 * d, 3 * d] : []);  // restored, not armed
  ctx.strokeStyle = sel ? "#ffe066" : "#ffe06688"; ctx.lineWidth = 2 * d;
  ctx.beginPath(); ctx.arc(px, py, 9 * d, 0, 2 * Math.PI); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(px - 5 * d, py); ctx.lineTo(px + 5 * d, py);
  ctx.moveTo(px, py - 5 * d); ctx.lineTo(px, py + 5 * d); ctx.stroke();
  ctx.setLineDash([]);
  arrow(g[0], g[1], g[2], 22 * d, sel ? "#ffe066" : "#ffe06688", 2);
}
function drawRobot(r, sel) {
  if (!r.measured) return false;
  const [x, y, th] = r.measured, [px, py] = toPx(x, y), d = view.dpr;
  const rad = Math.max(dash.field.robot_radius * view.s, 8 * d), col = STATE_COLOURS[r.state] || "#fff";
  const age = Date.now() / 1000 + dash.clockOffset - r.t;  // no telemetry for 1 s: faded
  ctx.globalAlpha = age > 1.0 ? 0.35 : 1.0;
  if (sel) {
    ctx.strokeStyle = "#ffffffcc"; ctx.lineWidth = 2 * d; ctx.setLineDash([4 * d, 3 * d]);
    ctx.beginPath(); ctx.arc(px, py, rad + 6 * d, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
  }
  ctx.fillStyle = "#0d1117"; ctx.strokeStyle = col; ctx.lineWidth = 3 * d;
  ctx.beginPath(); ctx.arc(px, py, rad, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  ctx.strokeStyle = col; ctx.lineWidth = 3 * d; ctx.beginPath(); ctx.moveTo(px, py);
  ctx.lineTo(px + (rad + 5 * d) * Math.cos(th), py - (rad + 5 * d) * Math.sin(th)); ctx.stroke();
  ctx.fillStyle = "#fff"; ctx.font = `700 ${11 * d}px system-ui`; ctx.textAlign = "center";
  ctx.textBaseline = "middle"; ctx.fillText(String(r.id), px, py);
  ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
  ctx.globalAlpha = 1.0;
  return true;
}
// the path being followed (telemetry `path`) and why: orange while avoiding, a ring of
// the closest gap, a red cross on a blocked goal
function drawAvoidance(r, sel) {
  if (!r.path || r.path.length < 2) return;
  const avoiding = r.avoidance === "avoiding" || r.avoidance === "blocked";
  const col = avoiding ? AVOID_COLOUR : (sel ? "#39c5ff99" : "#39c5ff44");
  polyline(r.path, col, sel || avoiding ? 2.5 : 1.2, avoiding ? [] : [2 * view.dpr, 3 * view.dpr]);
  if (avoiding && r.measured && typeof r.min_gap === "number") {
    const [px, py] = toPx(r.measured[0], r.measured[1]), d = view.dpr;
    ctx.strokeStyle = AVOID_COLOUR + "88"; ctx.lineWidth = 1.5 * d; ctx.setLineDash([3 * d, 3 * d]);
    ctx.beginPath(); ctx.arc(px, py, Math.max(r.min_gap * view.s, 10 * d), 0, 2 * Math.PI);
    ctx.stroke(); ctx.setLineDash([]);
  }
  if (r.avoidance === "blocked" && r.goal) {
    const [gx, gy] = toPx(r.goal[0], r.goal[1]), d = view.dpr, k = 7 * d;
    ctx.strokeStyle = STATE_COLOURS.blocked; ctx.lineWidth = 2.5 * d; ctx.beginPath();
    ctx.moveTo(gx - k, gy - k); ctx.lineTo(gx + k, gy + k);
    ctx.moveTo(gx - k, gy + k); ctx.lineTo(gx + k, gy - k); ctx.stroke();
  }
}
function draw() {
  drawField();
  let drawn = 0;
  const sel = dash.selected;
  for (const [id, tr] of dash.trails) {
    const s = id === sel;
    polyline(tr.meas, s ? "#ffffff55" : "#ffffff22", 1.5);
    polyline(tr.ref, s ? "#39c5ffdd" : "#39c5ff55", s ? 2.5 : 1.5, [6 * view.dpr, 4 * view.dpr]);
  }
  for (const id of dash.robots.keys()) drawGoal(id, id === sel);
  for (const r of dash.robots.values()) drawAvoidance(r, r.id === sel);
  for (const r of dash.robots.values()) {
    if (r.reference) {
      const [rx, ry] = toPx(r.reference[0], r.reference[1]);
      ctx.fillStyle = r.id === sel ? "#39c5ff" : "#39c5ff88";
      ctx.beginPath(); ctx.arc(rx, ry, 3.5 * view.dpr, 0, 2 * Math.PI); ctx.fill();
    }
    if (drawRobot(r, r.id === sel)) drawn += 1;
  }
  for (const u of dash.unidentified || []) {  // robots vision saw without an id
    const [ux, uy] = toPx(u.x, u.y);
    ctx.strokeStyle = u.team === "yellow" ? "#ffd400" : "#3b82f6"; ctx.lineWidth = 2 * view.dpr;
    ctx.setLineDash([4 * view.dpr, 3 * view.dpr]);
    ctx.beginPath(); ctx.arc(ux, uy, Math.max(0.04 * view.s, 7 * view.dpr), 0, 2 * Math.PI);
    ctx.stroke(); ctx.setLineDash([]);
    ctx.fillStyle = "#fff"; ctx.font = `700 ${11 * view.dpr}px system-ui`;
    ctx.fillText("?", ux - 3 * view.dpr, uy + 4 * view.dpr);
  }
  if (dash.ball) {
    const [bx, by] = toPx(dash.ball.x, dash.ball.y);
    ctx.fillStyle = "#ff8c1a"; ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5 * view.dpr;
    ctx.beginPath(); ctx.arc(bx, by, Math.max(0.021 * view.s, 5 * view.dpr), 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
  }
  if (dash.drag) {
    const { x, y, theta } = dash.drag;
    arrow(x, y, theta, 30 * view.dpr, "#ffffff", 2.5);
  }
  if (dash.estop) {
    ctx.fillStyle = "#ff4d4f22"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.fillStyle = "#ff4d4f"; ctx.font = `800 ${28 * view.dpr}px system-ui`; ctx.textAlign = "center";
    ctx.fillText("E-STOP ACTIVE", canvas.width / 2, 44 * view.dpr); ctx.textAlign = "start";
  }
  dash.drawnRobots = drawn;
  drawChart();
  requestAnimationFrame(draw);
}
function drawChart() {
  const W = chart.width, H = chart.height, d = view.dpr || 1;
  cctx.fillStyle = "#0d1117"; cctx.fillRect(0, 0, W, H);
  const s = dash.series.get(dash.selected) || [];
  const pad = { l: 34 * d, r: 38 * d, t: 8 * d, b: 18 * d };
  const tNow = s.length ? s[s.length - 1][0] : 0, t0 = tNow - CHART_SECONDS;
  const errMax = Math.max(5, ...s.map((p) => (p[1] || 0) * 100)) * 1.15;
  const delMax = Math.max(200, ...s.map((p) => (p[2] || 0) * 1000)) * 1.15;
  const X = (t) => pad.l + ((t - t0) / CHART_SECONDS) * (W - pad.l - pad.r);
  const Y = (v, m) => H - pad.b - (v / m) * (H - pad.t - pad.b);
  cctx.strokeStyle = "#30363d"; cctx.lineWidth = 1; cctx.font = `${10 * d}px system-ui`;
  cctx.fillStyle = "#8b949e";
  for (let i = 0; i <= 4; i++) {
    const y = pad.t + (i * (H - pad.t - pad.b)) / 4;
    cctx.beginPath(); cctx.moveTo(pad.l, y); cctx.lineTo(W - pad.r, y); cctx.stroke();
    cctx.fillText(((errMax * (4 - i)) / 4).toFixed(1), 2 * d, y + 3 * d);
    cctx.fillText(((delMax * (4 - i)) / 4).toFixed(0), W - pad.r + 4 * d, y + 3 * d);
  }
  cctx.fillText(`-${CHART_SECONDS} s`, pad.l, H - 4 * d); cctx.fillText("now", W - pad.r - 18 * d, H - 4 * d);
  const line = (idx, m, scale, col) => {
    cctx.strokeStyle = col; cctx.lineWidth = 2 * d; cctx.beginPath(); let on = false;
    for (const p of s) {
      if (p[idx] === null || p[idx] === undefined) { on = false; continue; }
      const x = X(p[0]), y = Y(p[idx] * scale, m);
      on ? cctx.lineTo(x, y) : cctx.moveTo(x, y); on = true;
    }
    cctx.stroke();
  };
  line(2, delMax, 1000, "#f0b429"); line(1, errMax, 100, "#39c5ff");
}

// ---------- side panel ----------
const fmt = (v, k, n) => (v === null || v === undefined ? "–" : (v * k).toFixed(n));
function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}
function renderPanel() {
  const ids = [...new Set([...dash.info.keys(), ...dash.robots.keys()])].sort((a, b) => a - b);
  const seen = ids.filter((id) => dash.robots.has(id) || (dash.info.get(id) || {}).seen);
  $("robotcount").textContent = `${seen.length} live · ${ids.length} known`;
  // rows are built as DOM nodes with textContent: no received string is parsed as HTML
  const key = JSON.stringify(seen.map((id) => {
    const r = dash.robots.get(id) || {}, info = dash.info.get(id) || {};
    return [id, id === dash.selected, r.state || info.state || null, r.controller || null,
      fmt(r.tracking_error, 100, 1), fmt(r.delay, 1000, 0), info.link_quality];
  }));
  const tb = document.querySelector("#robots tbody");
  if (tb.dataset.key !== key) {
    tb.dataset.key = key;
    tb.replaceChildren(...JSON.parse(key).map(([id, sel, state, ctrl, err, del, link]) => {
      const tr = el("tr", sel ? "sel" : "");
      tr.dataset.id = String(id);
      const dot = el("span", "dot"); dot.style.background = STATE_COLOURS[state] || "#555";
      const st = el("td"); st.append(dot, String(state || "–"));
      tr.append(el("td", "", String(id)), st, el("td", "", String(ctrl || "–")),
        el("td", "", err), el("td", "", del),
        el("td", "", link == null ? "–" : `${(link * 100).toFixed(0)}%`));
      return tr;
    }));
  }
  const id = dash.selected, r = dash.robots.get(id) || {};
  $("selid").textContent = id === null ? "–" : id;
  $("selstate").textContent = r.state || "–";
  $("selstate").style.background = (STATE_COLOURS[r.state] || "#333") + "33";
  $("selstate").style.color = STATE_COLOURS[r.state] || "#8b949e";
  $("selpose").textContent = r.measured
    ? `${r.measured[0].toFixed(3)}, ${r.measured[1].toFixed(3)} m · ${(r.measured[2] * 180 / Math.PI).toFixed(0)}°` : "–";
  const g = goalOf(id), stored = (dash.info.get(id) || {}).goal;
  const disarmed = !!(stored && stored.armed === false);
  $("selgoal").textContent = g ? `${g[0].toFixed(2)}, ${g[1].toFixed(2)} m · ${(g[2] * 180 / Math.PI).toFixed(0)}°` +
    (disarmed ? " (restored, not armed)" : "") : "none";
  $("armgoal").hidden = !disarmed;
  $("selerr").textContent = r.tracking_error == null ? "–" : `${(r.tracking_error * 100).toFixed(1)} cm`;
  $("seldelay").textContent = r.delay == null ? "–" : `${(r.delay * 1000).toFixed(0)} ms`;
}
document.querySelector("#robots tbody").addEventListener("click", (ev) => {
  const tr = ev.target.closest("tr"); if (tr) { dash.selected = Number(tr.dataset.id); renderPanel(); }
});

function setEstop(active) {
  dash.estop = !!active;
  const b = $("estop");
  b.classList.toggle("active", dash.estop);
  b.textContent = dash.estop ? "RELEASE E-STOP" : "E-STOP";
}
async function toggleEstop(forceOn) {
  try {
    const on = forceOn || !dash.estop;
    const e = on ? await api("POST", "/api/estop", { reason: "dashboard" }) : await api("DELETE", "/api/estop");
    setEstop(e.active); toast(e.active ? "E-stop sent to all robots" : "E-stop released", e.active);
  } catch (err) { toast(err.message, true); }
}
$("estop").addEventListener("click", () => toggleEstop(false));
document.addEventListener("keydown", (ev) => { if (ev.key === "Escape") toggleEstop(true); });

async function sendGoal(x, y, theta) {
  const id = dash.selected; if (id === null) { toast("select a robot first", true); return; }
  const body = { x, y, theta };
  if ($("ctrl").value) body.controller = $("ctrl").value;
  if ($("vmax").value) body.max_speed = Number($("vmax").value);
  try {
    const g = await api("PUT", `/api/robots/${id}/goal`, body);
    const info = dash.info.get(id) || {}; info.goal = g; dash.info.set(id, info);
    toast(`robot ${id} → (${x.toFixed(2)}, ${y.toFixed(2)}) ${(theta * 180 / Math.PI).toFixed(0)}°`);
  } catch (err) { toast(err.message, true); }
}
$("cleargoal").addEventListener("click", async () => {
  const id = dash.selected; if (id === null) return;
  try {
    await api("DELETE", `/api/robots/${id}/goal`);
    const info = dash.info.get(id) || {}; info.goal = null; dash.info.set(id, info);
    toast(`robot ${id}: goal cleared`);
  } catch (err) { toast(err.message, true); }
});

// pointer: click a robot to select; click/drag on the field to set a goal (+heading)
canvas.addEventListener("pointerdown", (ev) => {
  const [x, y] = eventField(ev);
  let best = null, bestD = 0.12;
  for (const r of dash.robots.values()) {
    if (!r.measured) continue;
    const dd = Math.hypot(r.measured[0] - x, r.measured[1] - y);
    if (dd < bestD) { best = r.id; bestD = dd; }
  }
  if (best !== null) { dash.selected = best; renderPanel(); return; }
  const r = dash.robots.get(dash.selected);
  const theta = r && r.measured ? Math.atan2(y - r.measured[1], x - r.measured[0]) : 0;
  dash.drag = { x, y, theta, moved: false };
  canvas.setPointerCapture(ev.pointerId);
});
canvas.addEventListener("pointermove", (ev) => {
  if (!dash.drag) return;
  const [x, y] = eventField(ev);
  if (Math.hypot(x - dash.drag.x, y - dash.drag.y) > 0.04) {
    dash.drag.theta = Math.atan2(y - dash.drag.y, x - dash.drag.x); dash.drag.moved = true;
  }
});
canvas.addEventListener("pointerup", () => {
  const d = dash.drag; dash.drag = null;
  if (!d) return;
  const f = dash.field, m = f.robot_radius;
  const x = Math.min(Math.max(d.x, f.x_min + m), f.x_max - m);
  const y = Math.min(Math.max(d.y, f.y_min + m), f.y_max - m);
  sendGoal(x, y, d.theta);
});

// ---------- polling: robots (goals, link) and health ----------
async function pollRobots() {
  try {
    const data = await api("GET", "/api/robots");
    for (const r of data.robots) dash.info.set(r.robot_id, r);
    if (dash.selected === null) { const s = data.robots.find((r) => r.seen); if (s) dash.selected = s.robot_id; }
  } catch (e) { /* shown by the connection indicator */ }
}
function chip(cls, text, title) {
  const c = el("span", "chip " + cls, text);
  if (title) c.title = title;
  return c;
}
async function pollHealth() {
  let h;
  try {
    const res = await fetch("/api/health");  // 503 (degraded) still carries the body
    h = await res.json();
  } catch (e) { $("services").replaceChildren(chip("down", "web unreachable")); return; }
  dash.health = h;
  const chips = (h.services || []).filter((s) => s.service !== "control-robot").map((s) => {
    const slow = s.lag_s !== null && s.lag_s > 0.5;
    const cls = !s.alive ? "down" : slow ? "slow" : "up";
    const lag = s.lag_s === null ? "" : ` · ${(s.lag_s * 1000).toFixed(0)} ms`;
    const inst = s.instance && s.instance !== "0" ? "/" + s.instance : "";
    return chip(cls, `${s.service}${inst}${lag}`, s.key);
  });
  const rl = h.radio_link;  // text only: the error comes off the bus
  for (const m of h.missing || []) {
    if (m === "radio link" && rl) chips.push(chip("down", `radio link down (${rl.send_errors} failed)`, rl.error || ""));
    else chips.push(chip("down", `missing: ${m}`));
  }
  if (!chips.length) chips.push(chip("down", "no services"));
  const key = JSON.stringify(chips.map((c) => [c.className, c.textContent, c.title]));
  if ($("services").dataset.key !== key) {
    $("services").dataset.key = key;
    $("services").replaceChildren(...chips);
  }
  const n = (h.goals_disarmed || []).length;
  $("armall").hidden = n === 0;
  $("armall").textContent = `ARM ${n} RESTORED GOAL${n === 1 ? "" : "S"}`;
  setEstop(h.estop);
}
async function armGoals(path, what) {
  try {
    await api("POST", path);
    toast(`${what} armed: robots will drive to them`);
    pollRobots(); pollHealth();
  } catch (err) { toast(err.message, true); }
}
$("armall").addEventListener("click", () => armGoals("/api/goals/arm", "restored goals"));
$("armgoal").addEventListener("click", () => {
  const id = dash.selected; if (id !== null) armGoals(`/api/robots/${id}/goal/arm`, `robot ${id}'s goal`);
});

async function init() {
  $("token").value = localStorage.getItem("soccer_token") || "";
  $("token").addEventListener("change", () => localStorage.setItem("soccer_token", $("token").value));
  try { dash.field = await api("GET", "/api/field"); } catch (e) { /* keep defaults */ }
  for (const c of dash.field.controllers || []) {
    const o = document.createElement("option"); o.value = c; o.textContent = c; $("ctrl").appendChild(o);
  }
  layout(); window.addEventListener("resize", layout);
  connect(); pollRobots(); pollHealth();
  setInterval(pollRobots, 1000); setInterval(pollHealth, 2000); setInterval(renderPanel, 200);
  requestAnimationFrame(draw);
}
init();
