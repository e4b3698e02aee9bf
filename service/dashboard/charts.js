"use strict";
// Canvas charts with a shared frame axis [x0, x1]; no libraries, no build step.
const Charts = (() => {
  const PAD = { l: 48, r: 8, t: 8, b: 18 };
  const DETECTOR_COLORS = ["#d62728", "#ff7f0e", "#9467bd", "#1f77b4", "#8c564b", "#17becf"];

  function frame(canvas) {
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.font = "11px system-ui, sans-serif";
    return ctx;
  }
  const plotWidth = (c) => c.width - PAD.l - PAD.r;
  const xOf = (c, f, x0, x1) => PAD.l + ((f - x0) / Math.max(1, x1 - x0)) * plotWidth(c);

  function frameAt(canvas, clientX, x0, x1) {
    // a click's frame, in canvas pixels (the canvas may be scaled by CSS)
    const rect = canvas.getBoundingClientRect();
    const px = ((clientX - rect.left) / rect.width) * canvas.width;
    const t = Math.min(1, Math.max(0, (px - PAD.l) / plotWidth(canvas)));
    return Math.round(x0 + t * (x1 - x0));
  }

  function axes(ctx, c, x0, x1, lo, hi) {
    ctx.strokeStyle = "#ccd"; ctx.fillStyle = "#667";
    ctx.strokeRect(PAD.l, PAD.t, plotWidth(c), c.height - PAD.t - PAD.b);
    if (lo != null) { ctx.fillText(fmt(hi), 2, PAD.t + 9); ctx.fillText(fmt(lo), 2, c.height - PAD.b); }
    ctx.fillText(String(x0), PAD.l, c.height - 4);
    const s = String(x1); ctx.fillText(s, c.width - PAD.r - ctx.measureText(s).width, c.height - 4);
  }
  function fmt(v) { return Math.abs(v) >= 1000 ? v.toFixed(0) : v.toPrecision(3); }

  function marker(ctx, c, f, x0, x1, color) {
    if (f == null || f < x0 || f > x1) return;
    const x = xOf(c, f, x0, x1);
    ctx.strokeStyle = color; ctx.beginPath();
    ctx.moveTo(x, PAD.t); ctx.lineTo(x, c.height - PAD.b); ctx.stroke();
  }

  function line(canvas, points, key, x0, x1, opts) {
    const ctx = frame(canvas);
    const pts = points.filter((p) => p[key] != null && isFinite(p[key]));
    let lo = Math.min(...pts.map((p) => p[key])), hi = Math.max(...pts.map((p) => p[key]));
    if (!pts.length) { lo = 0; hi = 1; }
    if (hi === lo) { hi += 1; lo -= 1; }
    axes(ctx, canvas, x0, x1, lo, hi);
    const yOf = (v) => canvas.height - PAD.b - ((v - lo) / (hi - lo)) * (canvas.height - PAD.t - PAD.b);
    ctx.strokeStyle = opts.color; ctx.lineWidth = 1.5; ctx.beginPath();
    pts.forEach((p, i) => {
      const x = xOf(canvas, p.frame, x0, x1), y = yOf(p[key]);
      if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y);
    });
    ctx.stroke(); ctx.lineWidth = 1;
    (opts.restores || []).forEach((r) => marker(ctx, canvas, r.target_frame, x0, x1, "#d62728"));
    marker(ctx, canvas, opts.picked, x0, x1, "#2a6ef5");
  }

  function timeline(canvas, violations, detectors, restores, x0, x1, picked) {
    const ctx = frame(canvas);
    const names = detectors.length ? detectors : ["(none)"];
    const rowH = (canvas.height - PAD.t - PAD.b) / names.length;
    ctx.strokeStyle = "#ccd"; ctx.strokeRect(PAD.l, PAD.t, plotWidth(canvas), canvas.height - PAD.t - PAD.b);
    names.forEach((name, i) => {
      ctx.fillStyle = "#667"; ctx.fillText(name.slice(0, 7), 2, PAD.t + rowH * (i + 0.6));
      ctx.fillStyle = DETECTOR_COLORS[i % DETECTOR_COLORS.length];
      violations.filter((v) => v.detector === name).forEach((v) => {
        ctx.fillRect(xOf(canvas, v.frame, x0, x1) - 1.5, PAD.t + rowH * i + 2, 3, rowH - 4);
      });
    });
    restores.forEach((r) => marker(ctx, canvas, r.target_frame, x0, x1, "#d62728"));
    marker(ctx, canvas, picked, x0, x1, "#2a6ef5");
  }

  function storage(canvas, run, checkpoints, x0, x1) {
    const ctx = frame(canvas);
    axes(ctx, canvas, x0, x1, null, null);
    const w = run.replay_window;
    if (w) {
      const a = xOf(canvas, w.oldest_frame, x0, x1), b = xOf(canvas, w.newest_frame, x0, x1);
      ctx.fillStyle = "rgba(42,110,245,.35)"; ctx.fillRect(a, PAD.t + 14, Math.max(2, b - a), 14);
    }
    ctx.strokeStyle = "#1d2330";
    checkpoints.forEach((cp) => {
      const x = xOf(canvas, cp.frame, x0, x1);
      ctx.beginPath(); ctx.moveTo(x, PAD.t + 2); ctx.lineTo(x, PAD.t + 12); ctx.stroke();
    });
  }

  return { line, timeline, storage, frameAt };
})();
