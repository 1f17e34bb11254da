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

$("file").addEventListener("change", () => {
  const f = $("file").files[0];
  if (!f) return;
  fileName = f.name.replace(/[^\w.\-]/g, "_");
  const reader = new FileReader();
  reader.onload = () => {
    const im = new Image();
    im.onload = () => {
      img = im;
      canvas.width = im.naturalWidth;
      canvas.height = im.naturalHeight;
      $("size").textContent = `${im.naturalWidth} x ${im.naturalHeight} px`;
      samples.length = 0;
      draw();
    };
    im.src = reader.result;
  };
  reader.readAsDataURL(f);
});

$("radius").addEventListener("input", draw);
$("undo").addEventListener("click", () => { samples.pop(); draw(); });
$("clear").addEventListener("click", () => { samples.length = 0; draw(); });
$("save").addEventListener("click", () => {
  const text = "u,v,class\n" + samples.map((s) => `${s.u},${s.v},${s.cls}`).join("\n") + "\n";
  const a = document.createElement("a");
  a.href = URL.createObjectURL(new Blob([text], { type: "text/csv" }));
  a.download = "SAMPLES.csv";
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
});

buttons();
