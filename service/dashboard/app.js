"use strict";
// The dashboard: polls the REST API (/api/v1) and draws; it has no other source of data.
const API = "/api/v1";
const POLL_MS = 1000;
const $ = (id) => document.getElementById(id);

const state = {
  info: null, runs: [], selected: null, run: null,
  points: [], since: -1, violations: [], sinceId: 0, checkpoints: [], restores: [],
  restoreCount: -1, checkpointKey: "", picked: null,
};

function headers(extra) {
  const h = Object.assign({}, extra || {});
  const token = $("token").value.trim() || localStorage.getItem("simguard-token") || "";
  if (token) h.Authorization = "Bearer " + token;
  return h;
}

async function api(path, opts) {
  const o = Object.assign({}, opts || {});
  o.headers = headers(o.headers);
  const res = await fetch(API + path, o);
  const body = res.status === 204 ? null : await res.json();
  if (!res.ok) {
    const err = new Error(body && body.message ? body.message : res.statusText);
    err.status = res.status;
    throw err;
  }
  return body;
}

function esc(v) {
  return String(v).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;",
    '"': "&quot;", "'": "&#39;" }[c]));
}
const num = (v, d) => (v == null ? "–" : Number(v).toFixed(d == null ? 1 : d));

function renderList() {
  $("runs").tBodies[0].innerHTML = state.runs.map((r) =>
    `<tr data-id="${esc(r.id)}" class="${r.id === state.selected ? "selected" : ""}">` +
    `<td>${esc(r.id)}</td><td>${esc(r.env_id)}</td>` +
    `<td><span class="state ${esc(r.state)}">${esc(r.state)}</span></td>` +
    `<td>${r.frame}</td><td>${num(r.mean_return)}</td></tr>`).join("");
}

function select(id) {
  if (id === state.selected) return;
  Object.assign(state, { selected: id, run: null, points: [], since: -1, violations: [],
    sinceId: 0, checkpoints: [], restores: [], restoreCount: -1, checkpointKey: "",
    picked: null });
  $("evidence").textContent = "click a violation for its evidence";
  renderList();
  pollRun().catch((e) => { $("conn").textContent = "error: " + e.message; });
}

function renderRun() {
  const r = state.run;
  $("detail").hidden = false;
  $("run-id").textContent = r.id;
  $("run-state").textContent = r.state;
  $("run-state").className = "state " + r.state;
  $("run-error").hidden = !r.error;
  $("run-error").textContent = r.error || "";
  const w = r.replay_window;
  const stats = [
    ["env", r.env_id], ["frame", r.frame], ["episodes", r.episodes ?? "–"],
    ["updates", r.updates ?? "–"], ["last return", num(r.last_return)],
    ["mean return", num(r.mean_return)], ["loss", num(r.loss, 4)], ["epsilon", num(r.epsilon, 3)],
    ["fps", num(r.fps, 0)], ["restores", r.restores],
    ["violations", Object.entries(r.violations).map(([k, v]) => `${k} ${v}`).join(", ") || "0"],
    ["replay window", w ? `${w.oldest_frame}–${w.newest_frame} (${w.size}/${w.capacity})` : "–"],
    ["oldest restorable", r.oldest_restorable_frame ?? "–"],
    ["checkpoints", `${r.checkpoints.count} (newest ${r.checkpoints.newest_frame ?? "–"})`],
    ["storage", (r.storage_bytes / 1e6).toFixed(2) + " MB"],
    ["digest", r.digest ? `${r.digest.slice(0, 12)}… @${r.digest_frame}` : "–"],
  ];
  $("stats").innerHTML = stats.map(([k, v]) => `<dt>${esc(k)}</dt><dd>${esc(v)}</dd>`).join("");
  $("btn-pause").disabled = r.state !== "running";
  $("btn-resume").disabled = !["paused", "stopped", "failed"].includes(r.state);
  $("btn-stop").disabled = !["pending", "running", "paused"].includes(r.state);
  draw();
}

function axisRange() {
  // the live frame lags the store by up to one status interval: cover both
  const last = state.points.length ? state.points[state.points.length - 1].frame : 0;
  const run = state.run || { frame: 0, checkpoints: {} };
  return [0, Math.max(1, run.frame, last, run.checkpoints.newest_frame || 0)];
}

function draw() {
  if (!state.run) return;
  const [x0, x1] = axisRange();
  const opts = { restores: state.restores, picked: state.picked };
  Charts.line($("chart-return"), state.points, "episode_return", x0, x1,
    Object.assign({ color: "#2a6ef5" }, opts));
  Charts.line($("chart-loss"), state.points, "loss", x0, x1, Object.assign({ color: "#ff7f0e" }, opts));
  Charts.line($("chart-fps"), state.points, "fps", x0, x1, Object.assign({ color: "#2ca02c" }, opts));
  const detectors = (state.info && state.info.detectors) || [];
  Charts.timeline($("chart-violations"), state.violations, detectors, state.restores, x0, x1,
    state.picked);
  Charts.storage($("chart-storage"), state.run, state.checkpoints, x0, x1);
  $("chart-return").dataset.points = String(
    state.points.filter((p) => p.episode_return != null).length);
}

function renderTables() {
  $("violations").tBodies[0].innerHTML = state.violations.slice(-200).reverse().map((v) =>
    `<tr data-vid="${v.id}"><td>${v.id}</td><td>${v.frame}</td><td>${esc(v.detector)}</td>` +
    `<td>${v.severity == null ? "∞" : num(v.severity, 2)}</td><td>${esc(v.action)}</td></tr>`).join("");
  $("restores").tBodies[0].innerHTML = state.restores.slice().reverse().map((r) =>
    `<tr data-rid="${r.id}"><td>${r.id}</td><td>${esc(r.reason)}</td><td>${r.target_frame}</td>` +
    `<td>${r.checkpoint_frame ?? "case " + r.case}</td><td>${r.frames_discarded}</td>` +
    `<td>${(r.seconds * 1000).toFixed(1)}</td></tr>`).join("");
}

let inflight = null;

function pollRun() {
  // one poll at a time: two would both append the same increments
  if (!inflight) inflight = pollRunOnce().finally(() => { inflight = null; });
  return inflight;
}

async function pollRunOnce() {
  const id = state.selected;
  if (!id) return;
  const enc = encodeURIComponent(id);
  const run = await api(`/runs/${enc}`);
  if (id !== state.selected) return;
  state.run = run;
  if (run.restores !== state.restoreCount) {  // a restore rewrote history: fetch it all again
    const restores = (await api(`/runs/${enc}/restores`)).restores;
    if (id !== state.selected) return;
    Object.assign(state, { restoreCount: run.restores, restores, points: [], since: -1 });
  }
  const m = await api(`/runs/${enc}/metrics?since=${state.since}&limit=5000`);
  if (id !== state.selected) return;
  state.points = state.points.concat(m.points);
  state.since = m.next_since;
  const v = await api(`/runs/${enc}/violations?since_id=${state.sinceId}`);
  if (id !== state.selected) return;
  state.violations = state.violations.concat(v.violations);
  state.sinceId = v.next_since_id;
  const key = `${run.checkpoints.count}:${run.checkpoints.newest_frame}`;
  if (key !== state.checkpointKey) {
    const cps = (await api(`/runs/${enc}/checkpoints`)).checkpoints;
    if (id !== state.selected) return;
    state.checkpointKey = key;
    state.checkpoints = cps;
  }
  renderRun();
  renderTables();
}

async function poll() {
  try {
    state.runs = (await api("/runs")).runs;
    if (!state.selected && state.runs.length) select(state.runs[0].id);
    renderList();
    await pollRun();
    $("conn").textContent = "live · " + new Date().toLocaleTimeString();
  } catch (e) {
    $("conn").textContent = e.status === 401 ? "token needed" : "error: " + e.message;
  } finally {
    setTimeout(poll, POLL_MS);
  }
}

async function act(path, body) {
  $("action-msg").textContent = "…";
  try {
    const opts = { method: "POST" };
    if (body) { opts.body = JSON.stringify(body); opts.headers = { "Content-Type": "application/json" }; }
    const out = await api(`/runs/${encodeURIComponent(state.selected)}/${path}`, opts);
    $("action-msg").textContent = path === "restore"
      ? `restored to frame ${out.frame_after} (${out.mode}), ${out.frames_discarded} frames discarded`
      : `${path}: ok`;
    await pollRun();
  } catch (e) {
    $("action-msg").textContent = `${path} failed (${e.status || "?"}): ${e.message}`;
  }
}

function pick(ev) {
  if (!state.run) return;
  const [x0, x1] = axisRange();
  state.picked = Charts.frameAt(ev.currentTarget, ev.clientX, x0, x1);
  $("restore-frame").value = String(state.picked);
  draw();
}

async function init() {
  try {
    state.info = await fetch(API + "/info").then((r) => r.json());
  } catch (e) {  // the daemon is not up (yet): try again
    $("conn").textContent = "cannot reach the daemon: " + e.message;
    setTimeout(init, 2000);
    return;
  }
  try {
    state.info.detectors = (await api("/detectors")).detectors.map((d) => d.name);
  } catch (e) { state.info.detectors = []; }
  $("token-box").hidden = !state.info.auth;
  $("token").value = localStorage.getItem("simguard-token") || "";
  $("token").addEventListener("change", () => localStorage.setItem("simguard-token", $("token").value.trim()));
  $("runs").addEventListener("click", (ev) => {
    const tr = ev.target.closest("tr[data-id]");
    if (tr) select(tr.dataset.id);
  });
  $("violations").addEventListener("click", (ev) => {
    const tr = ev.target.closest("tr[data-vid]");
    const v = tr && state.violations.find((x) => String(x.id) === tr.dataset.vid);
    if (v) $("evidence").textContent = JSON.stringify(v, null, 2);
  });
  for (const id of ["chart-return", "chart-loss", "chart-fps", "chart-violations", "chart-storage"]) {
    $(id).addEventListener("click", pick);
  }
  $("btn-pause").addEventListener("click", () => act("pause"));
  $("btn-resume").addEventListener("click", () => act("resume"));
  $("btn-stop").addEventListener("click", () => act("stop"));
  $("btn-restore").addEventListener("click", () => {
    const frame = parseInt($("restore-frame").value, 10);
    if (!Number.isInteger(frame) || frame < 0) {
      $("action-msg").textContent = "pick a frame on a chart first";
      return;
    }
    const body = { frame };
    if ($("restore-mode").value) body.mode = $("restore-mode").value;
    act("restore", body);
  });
  poll();
}

init();
