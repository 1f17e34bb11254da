// Colour samples for `soccer-host vision calibrate-colors --image FRAME --samples SAMPLES.csv`
// (docs/vision.md). Runs in the browser only; text goes in through textContent only.
"use strict";
const CLASSES = [
  ["ball", "#ff7a00"], ["yellow", "#ffe000"], ["blue", "#2080ff"], ["green", "#30e030"],
  ["pink", "#ff40c0"], ["field", "#2f6f2f"], ["line", "#ffffff"], ["other", "#888888"],
];
const $ = (id) => document.getElementById(id);
const canvas = $("frame");
const ctx = canvas.getContext("2d");
let img = null, fileName = "FRAME.png", current = "ball";
let frameBlob = null;  // the live frame's PNG, to download for calibrate-colors
const samples = [];  // {u, v, cls}

function buttons() {
  const box = $("classes");
  for (const [name, colour] of CLASSES) {
    const b = document.createElement("button");
    b.textContent = name;
    b.style.borderBottom = `4px solid ${colour}`;
    b.addEventListener("click", () => { current = name; select(); });
    b.dataset.cls = name;
    box.appendChild(b);
  }
  select();
}

function select() {
  for (const b of $("classes").children) b.classList.toggle("sel", b.dataset.cls === current);
}

function draw() {
  if (!img) return;
  ctx.drawImage(img, 0, 0);
  const r = Math.max(2, Number($("radius").value) || 0);
  for (const s of samples) {
    ctx.beginPath();
    ctx.arc(s.u + 0.5, s.v + 0.5, r, 0, 2 * Math.PI);
    ctx.strokeStyle = CLASSES.find((c) => c[0] === s.cls)[1];
    ctx.lineWidth = 1.5;
    ctx.stroke();
  }
  $("count").textContent = `(${samples.length})`;
  $("cmd").textContent = samples.length
    ? `soccer-host vision calibrate-colors --image ${fileName} --samples SAMPLES.csv ` +
      `--click-radius ${Number($("radius").value) || 0} --out colors.npz`
    : "";
}

function pixelOf(ev) {
  // pixel centres at integers: the top-left pixel's centre is (0, 0), as OpenCV
  const rect = canvas.getBoundingClientRect();
  const u = Math.floor((ev.clientX - rect.left) * canvas.width / rect.width);
  const v = Math.floor((ev.clientY - rect.top) * canvas.height / rect.height);
  return [Math.min(Math.max(u, 0), canvas.width - 1), Math.min(Math.max(v, 0), canvas.height - 1)];
}

canvas.addEventListener("click", (ev) => {
  if (!img) return;
  const [u, v] = pixelOf(ev);
  samples.push({ u, v, cls: current });
  draw();
});

canvas.addEventListener("contextmenu", (ev) => {
  ev.preventDefault();
  if (!samples.length) return;
  const [u, v] = pixelOf(ev);
  let best = 0;
  samples.forEach((s, i) => {
    const b = samples[best];
    if ((s.u - u) ** 2 + (s.v - v) ** 2 < (b.u - u) ** 2 + (b.v - v) ** 2) best = i;
  });
  samples.splice(best, 1);
  draw();
});

function show(blob, name) {
  // a data: URL (the page's CSP allows data: images, not blob:)
  const reader = new FileReader();
  reader.onload = () => {
    const im = new Image();
    im.onload = () => {
      img = im;
      fileName = name;
      canvas.width = im.naturalWidth;
      canvas.height = im.naturalHeight;
      $("size").textContent = `${name}: ${im.naturalWidth} x ${im.naturalHeight} px`;
      samples.length = 0;
      draw();
    };
    im.onerror = () => { $("status").textContent = "that file is not an image"; };
    im.src = reader.result;
  };
  reader.readAsDataURL(blob);
}

$("file").addEventListener("change", () => {
  const f = $("file").files[0];
  if (!f) return;
  frameBlob = null;
  $("saveframe").hidden = true;
  $("status").textContent = "";
  show(f, f.name.replace(/[^\w.\-]/g, "_"));
});

async function liveFrame() {
  const cam = Math.trunc(Number($("camera").value));
  if (!(cam >= 0 && cam <= 63)) { $("status").textContent = "camera must be 0..63"; return; }
  const headers = {};
  const tok = localStorage.getItem("soccer_token");  // set on the dashboard
  if (tok) headers.Authorization = "Bearer " + tok;
  $("status").textContent = `asking camera ${cam} ...`;
  let res;
  try {
    res = await fetch(`/api/vision/${cam}/frame`, { headers, cache: "no-store" });
  } catch (e) {
    $("status").textContent = "the server cannot be reached";
    return;
  }
  if (!res.ok) {
    let why = `HTTP ${res.status}`;
    try { why = (await res.json()).detail || why; } catch (e) { /* not JSON */ }
    if (res.status === 401) why = "unauthorised: set the API token on the dashboard";
    $("status").textContent = String(why);
    return;
  }
  frameBlob = await res.blob();
  const n = res.headers.get("X-Frame") || "0";
  $("status").textContent = `camera ${cam}, frame ${n}`;
  $("saveframe").hidden = false;
  show(frameBlob, `camera${cam}-frame${n.replace(/\D/g, "")}.png`);
}

function download(blob, name) {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

$("live").addEventListener("click", liveFrame);
$("saveframe").addEventListener("click", () => { if (frameBlob) download(frameBlob, fileName); });

$("radius").addEventListener("input", draw);
$("undo").addEventListener("click", () => { samples.pop(); draw(); });
$("clear").addEventListener("click", () => { samples.length = 0; draw(); });
$("save").addEventListener("click", () => {
  download(new Blob([samplesCsv()], { type: "text/csv" }), "SAMPLES.csv");
});

function samplesCsv() {
  return "u,v,class\n" + samples.map((s) => `${s.u},${s.v},${s.cls}`).join("\n") + "\n";
}

buttons();
window.calib = { samples, samplesCsv, get width() { return canvas.width; },
                 get height() { return canvas.height; }, get fileName() { return fileName; } };
