"use strict";
// The dashboard: polls the REST API (/api/v1) and draws; it has no other source of data.
const API = "/api/v1";
const POLL_MS = 1000;
const $ = (id) => document.getElementById(id);

const state = {
  info: null, runs: [], selected: null, run: null,
  points: [], since: -1, violations: [], sinceId: 0, checkpoints: [], restores: [],
  restoreCount: -1, checkpointKey: "", picked: null, audit: null, capsule: null,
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
const fmt = Charts.fmt;
const int = (v) => (v == null ? "–" : Number(v).toLocaleString("en-US"));
const PAGE = 5000;  // records per request; a poll pages until it has caught up
const LINES = {  // chart element: sample field, legend label, colour, height (px)
  "chart-return": ["episode_return", "return", "#2a6ef5", 170],
  "chart-loss": ["loss", "loss", "#e8590c", 130],
  "chart-fps": ["fps", "fps", "#2b8a3e", 110],
};
// no red among them: red is the restores' lane
const DETECTOR_COLORS = ["#e67700", "#7048e8", "#1971c2", "#0c8599", "#d6336c", "#5c940d"];

function renderList() {
  $("runs").tBodies[0].innerHTML = state.runs.map((r) =>
    `<tr data-id="${esc(r.id)}" class="${r.id === state.selected ? "selected" : ""}">` +
    `<td><div class="rid">${esc(r.id)}</div><div class="env">${esc(r.env_id)}</div></td>` +
    `<td><span class="state ${esc(r.state)}">${esc(r.state)}</span></td>` +
    `<td>${int(r.frame)}</td><td>${fmt(r.mean_return)}</td></tr>`).join("");
}

function select(id) {
  if (id === state.selected) return;
  Object.assign(state, { selected: id, run: null, points: [], since: -1, violations: [],
    sinceId: 0, checkpoints: [], restores: [], restoreCount: -1, checkpointKey: "",
    picked: null, audit: null });
  Charts.setRange(null);
  $("evidence").textContent = "click a violation for its evidence";
  state.capsule = null;
  $("capsule").hidden = true;
  renderList();
  pollRun().catch((e) => { $("conn").textContent = "error: " + e.message; });
}

// the learner and its options, e.g. "dueling_dqn + noisy + PER"
function algoLabel(config) {
  if (!config) return "–";
  return [config.algo, config.noisy ? "noisy" : null, config.prioritized ? "PER" : null]
    .filter(Boolean).join(" + ");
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
    ["env", r.env_id], ["algo", algoLabel(r.config)], ["update", r.update_impl || "–"],
    ["threads", r.torch_threads ?? "–"],
    ["frame", int(r.frame)],
    ["episodes", int(r.episodes)],
    ["updates", int(r.updates)], ["last return", fmt(r.last_return)],
    ["mean return", fmt(r.mean_return)], ["loss", fmt(r.loss, 4)],
    ["epsilon", fmt(r.epsilon)], ["fps", fmt(r.fps)], ["restores", int(r.restores)],
    ["violations", Object.entries(r.violations).map(([k, v]) => `${k} ${int(v)}`).join(", ") || "0"],
    ["replay window", w ? `${int(w.oldest_frame)}–${int(w.newest_frame)} (${int(w.size)}/${int(w.capacity)})` : "–"],
    ["oldest restorable", int(r.oldest_restorable_frame)],
    ["checkpoints", `${int(r.checkpoints.count)} (newest ${int(r.checkpoints.newest_frame)})`],
    ["storage", (r.storage_bytes / 1e6).toFixed(2) + " MB"],
    ["digest", r.digest ? `${r.digest.slice(0, 12)}… @${r.digest_frame}` : "–"],
  ];
  $("stats").innerHTML = stats.map(([k, v]) => `<dt>${esc(k)}</dt><dd>${esc(v)}</dd>`).join("");
  $("btn-pause").disabled = r.state !== "running";
  $("btn-resume").disabled = !["paused", "stopped", "failed"].includes(r.state);
  $("btn-stop").disabled = !["pending", "running", "paused"].includes(r.state);
  $("btn-audit").disabled = ["pending", "running", "paused"].includes(r.state) ||
    (state.audit != null && state.audit.state === "running");
  draw();
}

function newestFrame() {
  // the live frame lags the store by up to one status interval: cover both
  const last = state.points.length ? state.points[state.points.length - 1].frame : 0;
  const run = state.run || { frame: 0, checkpoints: {} };
  return Math.max(1, run.frame, last, run.checkpoints.newest_frame || 0);
}

function draw() {
  if (!state.run) return;
  if (!Charts.charts().length) {  // only once the panel is shown: uPlot sizes to its box
    for (const [id, [, label, color, height]] of Object.entries(LINES)) {
      Charts.line($(id), label, color, height);
    }
    Charts.laneChart($("chart-lanes"), $("lane-hover"));
  }
  const series = {};
  for (const [id, [key]] of Object.entries(LINES)) {
    const pts = state.points.filter((p) => p[key] != null && Number.isFinite(p[key]));
    series[id] = [pts.map((p) => p.frame), pts.map((p) => p[key])];
  }
  const known = (state.info && state.info.detectors) || [];
  const names = known.concat([...new Set(state.violations.map((v) => v.detector))]
    .filter((n) => !known.includes(n)));
  const lanes = names.map((name, i) => ({ name, color: DETECTOR_COLORS[i % DETECTOR_COLORS.length],
    frames: state.violations.filter((v) => v.detector === name).map((v) => v.frame) }));
  const w = state.run.replay_window;
  lanes.push({ name: "restores", color: "#c92a2a", frames: state.restores.map((r) => r.target_frame) },
    { name: "checkpoints", color: "#343a40", frames: state.checkpoints.map((c) => c.frame) },
    { name: "replay window", color: "#748ffc",
      band: w ? [w.oldest_frame, w.newest_frame] : null });
  Charts.update(series, lanes, newestFrame(), state.picked);
  $("chart-return").dataset.points = String(series["chart-return"][0].length);
  $("chart-lanes").dataset.restores = String(state.restores.length);
  $("chart-lanes").dataset.violations = String(state.violations.length);
}

// What a restore did: the paper mode's case, or the exact mode's source. A rollback at a
// violation restores to the live state (the violating step was never stored): no checkpoint.
function restoreKind(r) {
  if (r.mode === "paper") return `paper, case ${r.case ?? "?"}, weights ${r.weights_source}`;
  if (r.checkpoint_frame != null) return `exact, checkpoint ${int(r.checkpoint_frame)}`;
  return `exact, ${r.weights_source} state`;
}

// A violation's capsule: the states around it rendered by the server, the violating step's
// result first; the arrow keys step through the frames before and after.
async function showCapsule(vid) {
  const box = $("capsule");
  state.capsule = null;
  box.hidden = false;
  $("capsule-frame").removeAttribute("src");
  $("capsule-note").textContent = "loading the capsule…";
  try {
    const c = await api(`/runs/${encodeURIComponent(state.selected)}/violations/${vid}/capsule`);
    state.capsule = Object.assign(c, { k: c.at + 1 });
    await showFrame(c.at + 1);
  } catch (e) {
    $("capsule-note").textContent = e.status === 404 ? "no capsule stored for this violation"
      : `capsule: ${e.message}`;
  }
}

async function showFrame(k) {
  const c = state.capsule;
  c.k = k;
  const res = await fetch(c.frame_url.replace("{k}", String(k)), { headers: headers() });
  if (state.capsule !== c || c.k !== k) return;  // another frame or violation was asked for
  if (!res.ok) {
    const body = await res.json().catch(() => ({}));
    $("capsule-note").textContent = `frames: ${body.message || res.statusText}`;
    return;
  }
  const img = $("capsule-frame");
  if (img.src) URL.revokeObjectURL(img.src);
  img.src = URL.createObjectURL(await res.blob());
  const frame = c.first_frame + k - 1;
  const when = k === 0 ? `before frame ${int(c.first_frame)}`
    : k === c.at + 1 ? `after the violating step (frame ${int(c.frame)})` : `after frame ${int(frame)}`;
  $("capsule-note").textContent = `state ${k} of ${c.steps}: ${when}; ← → step` +
    (c.complete ? "" : " (the episode ended before the window)");
}

function renderTables() {
  $("violations").tBodies[0].innerHTML = state.violations.slice(-200).reverse().map((v) =>
    `<tr data-vid="${v.id}"><td>${v.id}</td><td>${int(v.frame)}</td><td>${esc(v.detector)}</td>` +
    `<td>${v.severity == null ? "∞" : fmt(v.severity)}</td><td>${esc(v.action)}</td></tr>`).join("");
  const byId = new Map(state.violations.map((v) => [v.id, v]));
  const reason = (r) => {
    if (r.violation_id == null) return esc(r.reason);
    const v = byId.get(r.violation_id);
    return `${v ? esc(v.detector) : esc(r.reason)} #${r.violation_id}`;
  };
  const shown = state.restores.slice(-200).reverse();
  $("restores").tBodies[0].innerHTML = shown.map((r) =>
    `<tr data-rid="${r.id}"><td>${r.id}</td><td>${reason(r)}</td>` +
    `<td class="kind">${esc(restoreKind(r))}</td><td>${int(r.target_frame)}</td>` +
    `<td>${int(r.frame_after)}</td><td>${int(r.frames_discarded)}</td>` +
    `<td>${fmt(r.seconds * 1000)}</td></tr>`).join("");
  $("restores-note").textContent = state.restores.length > shown.length
    ? `newest ${shown.length} of ${int(state.restores.length)}` : "";
}

// The frames of the violations in the run's surviving history (a restore that discarded
// history took its violations with it) and those the newest audit found that the run never saw.
function violationFrames() {
  const discarded = new Map(state.restores.map((r) => [r.id, r.frames_discarded > 0]));
  const frames = state.violations.filter((v) => v.restore_id == null || !discarded.get(v.restore_id))
    .map((v) => v.frame);
  const a = state.audit && state.audit.result;
  if (a) frames.push(...a.violations.filter((v) => !v.seen).map((v) => v.frame));
  return frames.sort((x, y) => x - y);
}

// Each checkpoint against the violations: a person picks one that predates the glitch.
function renderCheckpoints() {
  const frames = violationFrames();
  $("checkpoints").tBodies[0].innerHTML = state.checkpoints.slice().reverse().map((c) => {
    const before = frames.filter((f) => f < c.frame).length;
    const after = frames.length - before;
    const rel = before === 0
      ? (after ? `before every violation (first at ${int(frames[0])})` : "no violation known")
      : `after ${int(before)} violations (first at ${int(frames[0])}), ${int(after)} after it`;
    return `<tr data-frame="${c.frame}" class="${before === 0 ? "clean" : ""}">` +
      `<td>${int(c.frame)}</td><td>${esc(c.reason)}</td><td>${esc(rel)}</td></tr>`;
  }).join("");
}

function renderAudit() {
  const j = state.audit;
  if (!j) { $("audit-result").textContent = ""; return; }
  if (j.state === "running") {
    $("audit-result").textContent = `audit ${j.id}: ${int(j.frames_done)} / ${int(j.frames_total)} frames`;
    return;
  }
  if (j.state === "failed") {
    $("audit-result").textContent = `audit ${j.id} failed: ${j.error ? j.error.message : "?"}`;
    return;
  }
  const r = j.result;
  const d = r.divergence;
  const by = Object.entries(r.by_detector).map(([k, f]) => `${k} ${f.length} (first ${int(f[0])})`);
  $("audit-result").textContent = `audit ${j.id}: ${int(r.frames_resimulated)} of ` +
    `${int(r.frames_stored)} frames re-simulated, ` +
    (d ? `DIVERGED at frame ${int(d.frame)} (${d.field}); ` : "bit-identical; ") +
    `new violations: ${by.join(", ") || "none"}` + (r.cannot ? `; ${r.cannot}` : "");
}

async function followAudit(runId, jobId) {
  while (state.selected === runId) {
    const job = await api(`/runs/${encodeURIComponent(runId)}/audits/${jobId}`);
    if (state.selected !== runId) return;
    state.audit = job;
    renderAudit();
    renderCheckpoints();
    if (job.state !== "running") return;
    await new Promise((ok) => setTimeout(ok, 500));
  }
}

async function startAudit() {
  const runId = state.selected;
  $("action-msg").textContent = "…";
  try {
    const job = await api(`/runs/${encodeURIComponent(runId)}/audit`, { method: "POST",
      body: "{}", headers: { "Content-Type": "application/json" } });
    $("action-msg").textContent = `audit ${job.id} started`;
    await followAudit(runId, job.id);
  } catch (e) {
    $("action-msg").textContent = `audit failed (${e.status || "?"}): ${e.message}`;
  }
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
  for (let more = true; more;) {
    const m = await api(`/runs/${enc}/metrics?since=${state.since}&limit=${PAGE}`);
    if (id !== state.selected) return;
    state.points = state.points.concat(m.points);
    state.since = m.next_since;
    more = m.points.length === PAGE;
  }
  for (let more = true; more;) {
    const v = await api(`/runs/${enc}/violations?since_id=${state.sinceId}&limit=${PAGE}`);
    if (id !== state.selected) return;
    state.violations = state.violations.concat(v.violations);
    state.sinceId = v.next_since_id;
    more = v.violations.length === PAGE;
  }
  const key = `${run.checkpoints.count}:${run.checkpoints.newest_frame}`;
  if (key !== state.checkpointKey) {
    const cps = (await api(`/runs/${enc}/checkpoints`)).checkpoints;
    if (id !== state.selected) return;
    state.checkpointKey = key;
    state.checkpoints = cps;
  }
  renderRun();
  renderTables();
  renderCheckpoints();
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
    if (v) {
      $("evidence").textContent = JSON.stringify(v, null, 2);
      showCapsule(v.id);
    }
  });
  document.addEventListener("keydown", (ev) => {
    const c = state.capsule;
    if (!c || $("capsule").hidden || ev.target.closest("input, select, textarea")) return;
    const step = { ArrowLeft: -1, ArrowRight: 1 }[ev.key];
    if (step) {
      ev.preventDefault();
      showFrame(Math.min(c.steps, Math.max(0, c.k + step)));
    }
  });
  Charts.onPick((frame) => {
    state.picked = frame;
    $("restore-frame").value = String(frame);
    draw();
  });
  $("btn-pause").addEventListener("click", () => act("pause"));
  $("btn-resume").addEventListener("click", () => act("resume"));
  $("btn-stop").addEventListener("click", () => act("stop"));
  $("btn-audit").addEventListener("click", startAudit);
  $("checkpoints").addEventListener("click", (ev) => {
    const tr = ev.target.closest("tr[data-frame]");
    if (!tr) return;
    state.picked = parseInt(tr.dataset.frame, 10);
    $("restore-frame").value = tr.dataset.frame;
    $("restore-mode").value = "exact";
    draw();
  });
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
