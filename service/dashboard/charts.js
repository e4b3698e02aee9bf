"use strict";
// The dashboard's charts, on uPlot (uPlot.iife.min.js, vendored: see uPlot.LICENSE). Every chart
// plots against the run's frame and shares one x range and the cursor: drag to zoom, shift-drag
// to pan, ctrl+wheel zooms around the pointer, double-click shows the whole run again.
const Charts = (() => {
  const GUTTER = 108;  // css px left of every plot, so the plots line up above each other
  document.documentElement.style.setProperty("--gutter", `${GUTTER}px`);  // for style.css
  const BIN_PX = 3;   // one lane bar per this many css px: dense events become a histogram
  const SYNC_KEY = "frames";
  const charts = [];  // {el, u, kind: "line" | "lanes"}
  let full = [0, 1];  // the whole run
  let zoom = null;    // [min, max] while zoomed in, else null: follow the whole run
  let picked = null;
  let lanes = [];     // [{name, color, frames: number[]} | {name, color, band: [a, b] | null}]
  let onPick = () => {};

  // --- numbers --------------------------------------------------------------------------------

  // Significant digits, so small losses do not read 0.0000; scientific notation outside [1e-3, 1e6).
  function fmt(v, sig = 3) {
    if (v == null || !Number.isFinite(v)) return "–";
    const a = Math.abs(v);
    if (a === 0) return "0";
    if (a < 1e-3 || a >= 1e6) return v.toExponential(sig - 1);
    if (a >= 10 ** sig) return Math.round(v).toLocaleString("en-US");
    return String(Number(v.toPrecision(sig)));
  }
  function fmtFrame(v) {  // axis ticks: 950, 12.5k, 1.2M
    const a = Math.abs(v);
    if (a >= 1e6) return Number((v / 1e6).toPrecision(3)) + "M";
    if (a >= 1e4) return Number((v / 1e3).toPrecision(3)) + "k";
    return String(Math.round(v));
  }
  // frames are integers: no tick at 12.5
  const INCRS = [];
  for (let e = 0; e < 10; e++) for (const m of [1, 2, 5]) INCRS.push(m * 10 ** e);

  // --- the shared x range -----------------------------------------------------------------------

  const range = () => zoom || full;

  function setRange(r) {
    if (r && r[1] - r[0] < 2) return;  // two frames across is as close as it gets
    zoom = r && [Math.round(r[0]), Math.round(r[1])];
    if (zoom && zoom[0] <= full[0] && zoom[1] >= full[1]) zoom = null;  // zoomed out: follow
    const [min, max] = range();
    for (const c of charts) {
      c.u.setScale("x", { min, max });
      c.el.dataset.xMin = String(min);
      c.el.dataset.xMax = String(max);
    }
  }

  function zoomAround(u, px, factor) {
    const [a, b] = range();
    const f = u.posToVal(px, "x");
    setRange([f - (f - a) * factor, f + (b - f) * factor]);
  }

  let downX = null;  // where the last press began: a click that moved was a drag

  // uPlot wraps its own handlers with these: shift-drag pans instead of selecting, a
  // double-click shows the whole run on every chart
  const BIND = {
    mousedown: (u, targ, handler) => (e) => {
      if (e.button !== 0 || e.target !== targ) return;
      downX = e.clientX;
      if (!e.shiftKey) { handler(e); return; }
      const [a, b] = range(), perPx = (b - a) / targ.clientWidth;
      const move = (ev) => {
        const d = (ev.clientX - downX) * perPx;
        setRange([a - d, b - d]);
      };
      const up = () => {
        document.removeEventListener("mousemove", move);
        document.removeEventListener("mouseup", up);
      };
      document.addEventListener("mousemove", move);
      document.addEventListener("mouseup", up);
    },
    dblclick: () => (e) => { if (e.button === 0) setRange(null); },
  };

  function listen(u) {
    u.over.addEventListener("click", (e) => {
      const moved = downX != null && Math.abs(e.clientX - downX) > 3;
      if (!moved && !e.shiftKey) onPick(Math.max(0, Math.round(u.posToVal(e.offsetX, "x"))));
    });
    u.over.addEventListener("wheel", (e) => {
      if (!e.ctrlKey) return;  // a plain wheel scrolls the page
      e.preventDefault();
      zoomAround(u, e.offsetX, e.deltaY < 0 ? 0.8 : 1.25);
    }, { passive: false });
  }

  function options(el, height, extra) {
    const base = {
      width: Math.max(200, el.clientWidth), height,
      scales: { x: { time: false, range: (u, min, max) => [min, max] } },
      cursor: {
        // only the cursor is mirrored; a drag zooms through setRange, once, for all charts
        sync: { key: SYNC_KEY, filters: { pub: (type) => type !== "mousedown" && type !== "mouseup" } },
        drag: { x: true, y: false, setScale: false },
        y: false,  // the charts share frames, not values: no horizontal cursor line
        points: { size: 6 },
        bind: BIND,
      },
      hooks: {
        setSelect: [(u) => {
          const { left, width } = u.select;
          if (width > 2) setRange([u.posToVal(left, "x"), u.posToVal(left + width, "x")]);
          u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
        }],
        draw: [drawPicked],
      },
    };
    return Object.assign(base, extra);
  }

  function xAxis() {
    return { size: 28, incrs: INCRS, values: (u, ticks) => ticks.map(fmtFrame),
      font: "11px system-ui, sans-serif", stroke: "#556", grid: { stroke: "#eef0f3" } };
  }

  function drawPicked(u) {
    if (picked == null) return;
    const x = u.valToPos(picked, "x", true), { top, height, left, width } = u.bbox;
    if (x < left || x > left + width) return;
    u.ctx.save();
    u.ctx.strokeStyle = "#1d2330"; u.ctx.setLineDash([4, 3]);
    u.ctx.lineWidth = uPlot.pxRatio;
    u.ctx.beginPath(); u.ctx.moveTo(x, top); u.ctx.lineTo(x, top + height); u.ctx.stroke();
    u.ctx.restore();
  }

  function mount(el, kind, opts, data) {
    const u = new uPlot(opts, data, el);
    listen(u);
    const c = { el, u, kind };
    charts.push(c);
    return c;
  }

  // --- line charts ------------------------------------------------------------------------------

  function line(el, label, color, height) {
    const opts = options(el, height, {
      series: [
        { label: "frame", value: (u, v) => (v == null ? "–" : Math.round(v).toLocaleString("en-US")) },
        { label, stroke: color, width: 1.5, points: { show: false }, value: (u, v) => fmt(v, 4) },
      ],
      axes: [xAxis(), { size: GUTTER, font: "11px system-ui, sans-serif", stroke: "#556",
        grid: { stroke: "#eef0f3" }, values: (u, ticks) => ticks.map((v) => fmt(v)) }],
    });
    return mount(el, "line", opts, [[], []]);
  }

  // --- the event lanes ---------------------------------------------------------------------------

  function laneLabels(c) {
    // DOM labels in the gutter (readable, never cut), one per lane, centred on it
    const u = c.u, n = lanes.length;
    const top = u.bbox.top / uPlot.pxRatio, h = u.bbox.height / uPlot.pxRatio / n;
    let box = c.labels;
    if (!box || box.childElementCount !== n) {
      box?.remove();
      box = c.labels = document.createElement("div");
      box.className = "lane-labels";
      u.root.querySelector(".u-wrap").appendChild(box);
    }
    lanes.forEach((lane, i) => {
      const d = box.children[i] || box.appendChild(document.createElement("div"));
      d.className = "lane-label";
      d.textContent = lane.name;
      d.title = lane.frames ? `${lane.name}: ${lane.frames.length}` : lane.name;
      Object.assign(d.style, { top: `${top + i * h}px`, height: `${h}px`, lineHeight: `${h}px`,
        width: `${GUTTER - 6}px`, color: lane.color });
    });
  }

  function bins(u, frames) {
    const [a, b] = range(), n = Math.max(1, Math.ceil(u.bbox.width / uPlot.pxRatio / BIN_PX));
    const counts = new Uint32Array(n);
    for (const f of frames) {
      if (f < a || f > b) continue;
      counts[Math.min(n - 1, Math.floor(((f - a) / (b - a || 1)) * n))]++;
    }
    return counts;
  }

  function drawLanes(u) {
    const c = charts.find((x) => x.u === u);
    const ctx = u.ctx, { left, top, width, height } = u.bbox, h = height / lanes.length;
    ctx.save();
    lanes.forEach((lane, i) => {
      const y0 = top + i * h;
      ctx.fillStyle = i % 2 ? "#fafbfc" : "#f2f4f7";
      ctx.fillRect(left, y0, width, h);
      ctx.fillStyle = lane.color;
      if (lane.band) {  // the replay window
        const [a, b] = lane.band.map((f) => u.valToPos(f, "x", true));
        const x0 = Math.max(left, a), x1 = Math.min(left + width, b);
        if (x1 > x0) ctx.fillRect(x0, y0 + h * 0.2, Math.max(2, x1 - x0), h * 0.6);
        return;
      }
      // a bar per bin; height grows with the count (sqrt: one event stays visible next to 100s)
      const counts = bins(u, lane.frames), max = Math.max(1, ...counts);
      const bw = width / counts.length;
      counts.forEach((k, j) => {
        if (!k) return;
        const bh = h * (0.3 + 0.6 * Math.sqrt(k / max));
        ctx.fillRect(left + j * bw, y0 + h - bh - 1, Math.max(1, bw - 0.5 * uPlot.pxRatio), bh);
      });
    });
    ctx.restore();
    laneLabels(c);
  }

  function laneChart(el, hoverEl) {
    const opts = options(el, laneHeight(), {
      legend: { show: false },
      series: [{}, { scale: "lanes", show: true, stroke: "transparent" }],
      scales: { x: { time: false, range: (u, min, max) => [min, max] },
        lanes: { auto: false, range: [0, 1] } },
      axes: [xAxis(), { scale: "lanes", size: GUTTER, show: true, splits: () => [],
        values: () => [], grid: { show: false }, ticks: { show: false } }],
    });
    opts.hooks.draw.unshift(drawLanes);
    opts.hooks.setCursor = [(u) => hover(u, hoverEl)];
    return mount(el, "lanes", opts, [[0, 1], [null, null]]);
  }
  const laneHeight = () => Math.max(1, lanes.length) * 17 + 36;

  function hover(u, out) {
    const left = u.cursor.left;
    if (left == null || left < 0) { out.textContent = ""; return; }
    // the bin under the pointer, as drawn
    const [a, b] = range(), n = bins(u, []).length;
    const j = Math.min(n - 1, Math.floor((left / (u.bbox.width / uPlot.pxRatio)) * n));
    const lo = a + ((b - a) * j) / n, hi = a + ((b - a) * (j + 1)) / n;
    const parts = lanes.filter((l) => l.frames).map((l) =>
      [l.name, l.frames.filter((f) => f >= lo && f < hi).length]).filter(([, k]) => k);
    out.textContent = `frames ${Math.ceil(lo).toLocaleString("en-US")}–` +
      `${Math.floor(hi).toLocaleString("en-US")}: ` +
      (parts.length ? parts.map(([name, k]) => `${name} ${k}`).join(", ") : "no events");
  }

  // --- what app.js calls ------------------------------------------------------------------------

  // series: {chart element id: [frames, values]}; events: the lanes; x1: the run's newest frame
  function update(series, events, x1, pickedFrame) {
    full = [0, Math.max(1, x1)];
    picked = pickedFrame;
    lanes = events;
    for (const c of charts) {
      if (c.kind === "line") c.u.setData(series[c.el.id], false);
      else if (c.u.height !== laneHeight()) c.u.setSize({ width: c.u.width, height: laneHeight() });
    }
    setRange(zoom);
  }

  function resize() {
    for (const c of charts) {
      const width = Math.max(200, c.el.clientWidth);
      if (width !== c.u.width) c.u.setSize({ width, height: c.u.height });
    }
  }
  window.addEventListener("resize", resize);

  return {
    line, laneChart, update, setRange, fmt, fmtFrame,
    range: () => range().slice(),
    onPick: (fn) => { onPick = fn; },
    charts: () => charts.map((c) => c.u),
  };
})();
