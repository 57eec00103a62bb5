// The labelling page of `vsprite label DIR`: shows a candidate transition i→j as
// the pairs (i, j−1) and (i+1, j), loops a preview … i−1, i, j, j+1 … on the plate,
// and sends the verdict. The next pair appears only after the server has the
// label on disk (its reply carries the next pair).
"use strict";

const $ = (id) => document.getElementById(id);
const SOURCES = ["human", "estimate", "truth"];
const ui = { busy: false, pair: null, start: 0, sprites: new Map(), plate: new Image() };
window.labeller = ui;  // for tests and curious users

// The server makes a token at each launch and puts it in the page; POSTs carry it.
const TOKEN = document.querySelector('meta[name="vsprite-token"]')?.content || "";

async function api(path, body) {
  const init = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json", "X-Vsprite-Token": TOKEN },
    body: JSON.stringify(body),
  };
  const reply = await fetch(path, init);
  const data = await reply.json();
  if (!reply.ok) throw new Error(data.error || reply.statusText);
  return data;
}

function setStatus(text, isError = false) {
  $("status").textContent = text;
  $("status").classList.toggle("error", isError);
}

async function act(path, body, busyText) {
  if (ui.busy) return;
  ui.busy = true;
  refreshButtons();
  if (busyText) setStatus(busyText);
  try {
    show(await api(path, body));
  } catch (err) {
    setStatus(err.message, true);
  } finally {
    ui.busy = false;
    refreshButtons();
  }
}

function verdict(label) {
  if (ui.pair) act("/api/label", { i: ui.pair.i, j: ui.pair.j, label: label });
}

function show(state) {
  ui.state = state;
  showCounts(state.counts, state.by_class);
  showPair(state.pair);
  showReport(state.report);
  const human = state.counts.human;
  setStatus(state.pair ? `${human[1] + human[0]} human labels so far`
                       : "No more pairs to propose: train, or stop here.");
  refreshButtons();
}

function refreshButtons() {
  const s = ui.state;
  $("btn-yes").disabled = $("btn-no").disabled = $("btn-skip").disabled = ui.busy || !ui.pair;
  $("btn-undo").disabled = ui.busy || !(s && s.can_undo);
  $("btn-train").disabled = ui.busy;
}

function showCounts(counts, byClass) {
  const body = $("counts").tBodies[0];
  body.replaceChildren();
  for (const [source, row] of [...SOURCES.map((s) => [s, counts[s]]), ["all", byClass]]) {
    const tr = body.insertRow();
    tr.insertCell().textContent = source;
    for (const label of [1, 0]) {
      const cell = tr.insertCell();
      cell.id = `count-${source}-${label}`;
      cell.textContent = row[label];
    }
  }
}

function showPair(pair) {
  ui.pair = pair;
  document.body.dataset.pair = pair ? `${pair.i},${pair.j}` : "";
  if (!pair) return;
  $("pair-title").textContent = `transition ${pair.i} → ${pair.j}`;
  const verdicts = { 1: "acceptable", 0: "unacceptable", null: "unsure" };
  const stored = pair.guess.estimate === null ? "" :
    ` The rough estimator labelled it ${verdicts[pair.guess.estimate]}; your label replaces that.`;
  $("guess").textContent = `The ${pair.guess.by} says: ${verdicts[pair.guess.label]}.${stored}`;
  const tiles = pair.tiles.flat();
  const scale = Math.min(4, 140 / Math.max(...tiles.map((t) => Math.max(t.w, t.h))));
  pair.tiles.forEach((row, r) => row.forEach((tile, c) => {
    const img = $(`tile-${r}-${c}`);
    img.src = `/sprite/${tile.sample}.png`;
    img.width = Math.round(tile.w * scale);
    img.height = Math.round(tile.h * scale);
    $(`cap-${r}-${c}`).textContent = `${tile.name} = ${tile.sample} (frame ${tile.frame})`;
  }));
  for (const f of pair.preview.frames) spriteImage(f.sample);
  const after = document.createElement("div");
  after.className = "after";
  after.style.width = `${100 * (1 - pair.preview.jump / pair.preview.frames.length)}%`;
  $("timeline").replaceChildren(after, $("playhead"));
  ui.start = performance.now();
}

function spriteImage(sample) {
  if (!ui.sprites.has(sample)) {
    const img = new Image();
    img.src = `/sprite/${sample}.png`;
    ui.sprites.set(sample, img);
  }
  return ui.sprites.get(sample);
}

function showReport(report) {
  if (!report) return;
  const held = report.held_out, learned = held.learned, g = report.graph;
  const pct = (v) => `${(100 * v).toFixed(1)} %`;
  $("report").textContent = `FP rate ${pct(learned.fp_rate)}, FN rate ${pct(learned.fn_rate)}, ` +
    `ROC AUC ${learned.auc.toFixed(3)} (L2 alone ${held.l2.auc.toFixed(3)}) on ` +
    `${held.n[0] + held.n[1]} held-out transitions; trained on ${report.used[0]} unacceptable ` +
    `and ${report.used[1]} acceptable, measured against ${held.against ?? "labels of unknown source (train again)"}. ` +
    `The graph keeps ${g.samples_kept} of ${g.samples} samples (${pct(g.samples_kept / g.samples)}), ` +
    `${g.samples_alive} of the ${g.samples_usable ?? g.samples} usable with a choice of successor` +
    (g.samples_alive < 0.8 * (g.samples_usable ?? g.samples) ? ": label more pairs, then train again." : ".");
  const key = JSON.stringify(report);
  if (ui.reportShown !== key) {  // a new training: reload the curve past the cache
    $("roc").src = `/out/roc.png?v=${Date.now()}`;
    $("roc").hidden = false;
    ui.reportShown = key;
  }
}

// One preview frame per source frame (p_k = p_{k−1} + v(s_k) is precomputed by
// the server), then a short hold so the loop's restart is visible.
function drawPreview(now) {
  requestAnimationFrame(drawPreview);
  if (!ui.pair || !ui.plate.complete || !ui.plate.naturalWidth) return;
  const pv = ui.pair.preview, n = pv.frames.length, hold = Math.max(1, Math.round(pv.fps * 0.4));
  const k = Math.min(n - 1, Math.floor((Math.max(0, now - ui.start) * pv.fps) / 1000) % (n + hold));
  drawFrame(k);
  $("playhead").style.left = `${(100 * k) / n}%`;
  ui.drawn = (ui.drawn || 0) + 1;
}

// Preview frame k: the plate's view box fitted into the canvas, the sprite's
// crop drawn at its top-left so that its centroid lands on p_k.
function drawFrame(k) {
  const pv = ui.pair.preview, frame = pv.frames[k], canvas = $("preview"), g = canvas.getContext("2d");
  const [vx, vy, vw, vh] = pv.view;
  const scale = Math.min(canvas.width / vw, canvas.height / vh);
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.fillStyle = "#000";
  g.fillRect(0, 0, canvas.width, canvas.height);
  g.setTransform(scale, 0, 0, scale, (canvas.width - vw * scale) / 2 - vx * scale,
                 (canvas.height - vh * scale) / 2 - vy * scale);
  g.drawImage(ui.plate, 0, 0);
  const sprite = spriteImage(frame.sample);
  if (sprite.complete && sprite.naturalWidth) g.drawImage(sprite, frame.left, frame.top);
}
ui.drawFrame = drawFrame;

const KEYS = { y: () => verdict(1), n: () => verdict(0), u: () => act("/api/undo", {}),
               s: () => act("/api/skip", {}) };

document.addEventListener("keydown", (ev) => {
  if (ev.ctrlKey || ev.metaKey || ev.altKey || ev.repeat) return;
  const action = KEYS[ev.key.toLowerCase()];
  if (action) { ev.preventDefault(); action(); }
});
$("btn-yes").onclick = () => verdict(1);
$("btn-no").onclick = () => verdict(0);
$("btn-undo").onclick = KEYS.u;
$("btn-skip").onclick = KEYS.s;
$("btn-train").onclick = () => act("/api/train", {}, "training…");

ui.plate.src = "/plate.png";
act("/api/next");
requestAnimationFrame(drawPreview);
