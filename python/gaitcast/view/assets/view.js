// gaitcast live view: draws the state the server sends (Server-Sent Events, live) or returns for
// a time (replay). Plain canvas code, no libraries: the page must work offline.
"use strict";

const $ = (id) => document.getElementById(id);
const C = { blue: "#1f6fd1", orange: "#e07b00", black: "#222", green: "#2e9d4f", purple: "#7b3fb8",
            red: "#c9302c", amber: "#d99a00", grid: "#e6e9ed", axis: "#6b7785" };
let updates = 0;

function setv(id, text, value) {
  const el = $(id);
  if (!el) return;
  el.textContent = text;
  el.dataset.value = value === undefined ? text : (value === null ? "" : String(value));
}
const fmt = (v, nd = 1) => (v === null || v === undefined || Number.isNaN(v)) ? "-" : Number(v).toFixed(nd);

function badge(id, text, colour) {
  const el = $(id);
  el.className = "badge " + colour;
  setv(id, text || "-", text || "");
}
const STATE_COLOUR = { ACTIVE: "green", IDLE: "grey", SAFE: "amber", FAULT: "red" };
const POLICY_COLOUR = { run: "green", hold: "amber", safe: "amber", lost: "red", warmup: "grey" };
const ACTION_COLOUR = { sent: "green", held: "amber", stale: "red", safe: "amber" };

// ---- plotting -------------------------------------------------------------------------------
function niceStep(span, n) {
  const raw = span / Math.max(1, n), p = Math.pow(10, Math.floor(Math.log10(raw)));
  const m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

function prep(canvas) {
  const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth;
  if (!canvas._h) canvas._h = canvas.height;     // the height attribute, in CSS pixels
  const H = canvas._h;
  if (canvas.width !== Math.round(w * dpr) || canvas._dpr !== dpr) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(H * dpr); canvas._dpr = dpr;
    canvas.style.height = H + "px";
  }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, H);
  return { g, w, h: H };
}

// opts: {x0, x1, y0, y1, ylabel, xlabel, series: [{x, y, colour, width, dash, points}], now, yfix}
function plot(canvas, o) {
  const { g, w, h } = prep(canvas);
  const L = o.compact ? 4 : 46, R = 10, T = o.compact ? 3 : 6, B = o.xlabel ? 28 : (o.noX ? 3 : 16);
  const pw = w - L - R, ph = h - T - B;
  let y0 = o.y0, y1 = o.y1;
  if (y0 === undefined) {
    let lo = Infinity, hi = -Infinity;
    for (const s of o.series) for (const v of s.y) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!Number.isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < (o.minSpan || 1e-9)) { const m = (hi + lo) / 2; lo = m - (o.minSpan || 1) / 2; hi = m + (o.minSpan || 1) / 2; }
    const pad = (hi - lo) * 0.08; y0 = o.zero ? 0 : lo - pad; y1 = hi + pad;
  }
  const X = (x) => L + (x - o.x0) / (o.x1 - o.x0) * pw, Y = (y) => T + (1 - (y - y0) / (y1 - y0)) * ph;
  g.font = "11px system-ui, sans-serif"; g.lineWidth = 1;
  const ys = niceStep(y1 - y0, Math.max(2, Math.floor(ph / 28)));
  g.textAlign = "right"; g.textBaseline = "middle";
  for (let v = Math.ceil(y0 / ys) * ys; v <= y1 + 1e-9 && !o.compact; v += ys) {
    g.strokeStyle = C.grid; g.beginPath(); g.moveTo(L, Y(v)); g.lineTo(L + pw, Y(v)); g.stroke();
    g.fillStyle = C.axis; g.fillText(+v.toPrecision(4) + "", L - 4, Y(v));
  }
  const xs = niceStep(o.x1 - o.x0, Math.max(2, Math.floor(pw / 70)));
  g.textAlign = "center"; g.textBaseline = "top";
  for (let v = Math.ceil(o.x0 / xs) * xs; v <= o.x1 + 1e-9; v += xs) {
    g.strokeStyle = C.grid; g.beginPath(); g.moveTo(X(v), T); g.lineTo(X(v), T + ph); g.stroke();
    if (!o.noX) { g.fillStyle = C.axis; g.fillText(+v.toFixed(2) + "", X(v), T + ph + 3); }
  }
  g.strokeStyle = "#b9c1ca"; g.strokeRect(L, T, pw, ph);
  if (o.xlabel) { g.fillStyle = C.axis; g.fillText(o.xlabel, L + pw / 2, T + ph + 15); }
  if (o.ylabel) {
    g.save(); g.translate(11, T + ph / 2); g.rotate(-Math.PI / 2); g.textBaseline = "middle";
    g.fillText(o.ylabel, 0, 0); g.restore();
  }
  g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  for (const band of o.bands || []) {
    g.fillStyle = band.colour; g.fillRect(L, Y(band.y1), pw, Y(band.y0) - Y(band.y1));
  }
  for (const s of o.series) {
    g.strokeStyle = s.colour; g.fillStyle = s.colour; g.lineWidth = s.width || 1.5;
    g.setLineDash(s.dash || []);
    if (s.points) {
      for (let i = 0; i < s.x.length; i++) if (s.y[i] !== null && s.x[i] !== null) {
        g.beginPath(); g.arc(X(s.x[i]), Y(s.y[i]), s.r || 2.5, 0, 7); g.fill();
      }
      continue;
    }
    g.beginPath(); let pen = false;
    for (let i = 0; i < s.x.length; i++) {
      if (s.y[i] === null || s.x[i] === null) { pen = false; continue; }
      if (pen) g.lineTo(X(s.x[i]), Y(s.y[i])); else { g.moveTo(X(s.x[i]), Y(s.y[i])); pen = true; }
    }
    g.stroke();
  }
  g.setLineDash([]);
  if (o.scaleLabel) {          // compact plots: the full-scale value instead of a y axis
    g.fillStyle = C.axis; g.textAlign = "left"; g.textBaseline = "top";
    g.fillText(o.scaleLabel(y1), L + 4, T + 1);
  }
  if (o.now !== undefined && o.now !== null) {
    g.strokeStyle = "#888"; g.setLineDash([3, 3]); g.lineWidth = 1;
    g.beginPath(); g.moveTo(X(o.now), T); g.lineTo(X(o.now), T + ph); g.stroke(); g.setLineDash([]);
  }
  g.restore();
}

// ---- panels ---------------------------------------------------------------------------------
function drawAngle(s) {
  const sr = s.series; if (!sr) return;
  const now = sr.t_now_s, x1 = now + s.horizon_ms / 1000 * 1.6, x0 = x1 - 10;
  const held = { x: [], y: [] };
  sr.action.forEach((a, i) => { if (a !== "sent") { held.x.push(sr.t_for_s[i]); held.y.push(sr.predicted_deg[i]); } });
  const series = [
    { x: sr.t_meas_s, y: sr.measured_deg, colour: C.orange, width: 1.8 },
    { x: sr.t_for_s, y: sr.predicted_deg, colour: C.blue, width: 1.8 },
    { x: held.x, y: held.y, colour: C.red, points: true, r: 3 },
  ];
  const hasTrue = sr.true_deg.some((v) => v !== null);
  if (hasTrue) series.unshift({ x: sr.t_for_s, y: sr.true_deg, colour: C.black, width: 1.2, dash: [4, 3] });
  $("legend-true").hidden = !hasTrue;
  plot($("plot-angle"), { x0, x1, series, now, ylabel: "knee flexion (deg)", xlabel: "session time (s)", minSpan: 10 });
}

function drawPhase(s) {
  const sr = s.series; if (!sr) return;
  const now = sr.t_now_s, x1 = now + s.horizon_ms / 1000 * 1.6, x0 = x1 - 10;
  plot($("plot-phase"), { x0, x1, y0: 0, y1: 1, now, ylabel: "phase", series: [
    { x: sr.t_s, y: sr.phase_start, colour: C.green, width: 1.4 },
    { x: sr.t_s, y: sr.phase_end, colour: C.purple, width: 1.4 }] });
}

function drawLatency(s) {
  const sr = s.series; if (!sr) return;
  const now = sr.t_now_s, x1 = now + s.horizon_ms / 1000 * 1.6, x0 = x1 - 10;
  plot($("plot-latency"), { x0, x1, now, zero: true, minSpan: 6, ylabel: "ms",
    bands: [{ y0: 5, y1: s.period_ms, colour: "rgba(217,154,0,0.08)" }, { y0: s.period_ms, y1: 1e6, colour: "rgba(201,48,44,0.10)" }],
    series: [{ x: sr.t_s, y: sr.total_ms, colour: C.blue, points: true, r: 1.8 }] });
}

function emgRows(e) {
  const box = $("emg-rows");
  if (box.dataset.n === String(e.channels.length)) return;
  box.innerHTML = "";
  box.dataset.n = String(e.channels.length);
  e.channels.forEach((name, j) => {
    const row = document.createElement("div");
    row.className = "emg-row"; row.id = "emg-" + j;
    row.innerHTML = `<span class="ch">${escapeHtml(name)}</span><canvas height="44"></canvas><span class="rms"></span><span class="flags"></span>`;
    box.appendChild(row);
  });
}

function drawEmg(s) {
  const e = s.emg;
  if (!e || !e.channels.length) { $("emg-none").hidden = false; return; }
  emgRows(e);
  // volts are shown in microvolts, the unit sEMG amplitudes are read in
  const k = e.units === "V" ? 1e6 : 1, unit = e.units === "V" ? "\u00b5V" : (e.units || "raw units");
  $("emg-units").textContent = unit;
  const now = s.series ? s.series.t_now_s : (e.t_s.length ? e.t_s[e.t_s.length - 1] : 0);
  const x1 = now + s.horizon_ms / 1000 * 1.6, x0 = x1 - 10;
  e.channels.forEach((name, j) => {
    const row = $("emg-" + j), f = e.flags[j];
    plot(row.querySelector("canvas"), { x0, x1, zero: true, minSpan: 1e-9, now, compact: true,
      noX: j < e.channels.length - 1, scaleLabel: (top) => `${+top.toPrecision(2)} ${unit}`,
      series: [{ x: e.t_s, y: e.env_q[j].map((v) => (v < 0 ? null : v / 1000 * e.env_scale[j] * k)),
                 colour: f.flat || f.saturated ? C.red : C.blue, width: 1.3 }] });
    row.querySelector(".rms").textContent = f.rms === null ? "-" : `${(f.rms * k).toPrecision(3)} ${unit}`;
    const fl = [];
    if (f.saturated) fl.push('<span class="badge red">SATURATED</span>');
    if (f.flat) fl.push('<span class="badge red">FLAT</span>');
    if (f.repaired) fl.push(`<span class="badge amber">REPAIRED ${f.repaired}</span>`);
    const flagsEl = row.querySelector(".flags");
    flagsEl.innerHTML = fl.length ? fl.join("") : '<span class="ok">&#10003; ok</span>';
    flagsEl.dataset.value = [f.saturated ? "saturated" : "", f.flat ? "flat" : "", f.repaired ? "repaired" : ""].filter(Boolean).join(",");
  });
  $("sat-note").textContent = e.saturation_check ? "" :
    "saturation check off: the bundle has no amplifier range (gaitcast export --saturation)";
}

function drawLatencyTable(s) {
  const st = s.latency.stages, latest = (s.latest && s.latest.stages_ms) || {};
  const rows = ["queue", "wait", "compute", "send", "wire", "device", "total"];
  const cls = (name, v) => (v === null ? "" : name === "total" ? (v > s.period_ms ? "bad" : v > 5 ? "warn" : "") : "");
  $("lat-body").innerHTML = rows.map((k) => {
    const q = st[k] || {};
    return `<tr class="${k === "total" ? "total" : ""}" id="lat-${k}"><td>${k}</td><td>${fmt(latest[k], 2)}</td>` +
      `<td>${fmt(q.p50, 2)}</td><td class="${cls(k, q.p99)}" data-value="${q.p99 ?? ""}">${fmt(q.p99, 2)}</td><td class="${cls(k, q.max)}">${fmt(q.max, 2)}</td></tr>`;
  }).join("");
  setv("lat-window", String(s.latency.window_s));
  $("lat-note").textContent = (st.device && st.device.n === 0 && s.mode === "live") ?
    "device (apply) times come from the device's log when the session ends; until then total ends at the device's receive time" : "";
}

function render(s) {
  updates += 1;
  setv("updates", String(updates));
  if (s.error) { badge("conn", "view error", "red"); return; }
  setv("rows", String(s.rows));
  setv("session-name", s.session);
  $("session-route").textContent = s.meta && s.meta.source ? `${s.meta.source} \u2192 ${s.meta.sink}` : "";
  setv("session-time", fmt(s.t_s, 1), s.t_s);
  document.querySelectorAll(".hz").forEach((el) => { el.textContent = String(s.horizon_ms); });
  $("horizon-ms").textContent = String(s.horizon_ms);
  $("period-ms").textContent = String(s.period_ms);
  if (s.mode === "live") {
    if (s.ended) badge("conn", "session ended" + (s.end_reason ? ": " + s.end_reason : ""), "grey");
    else if (!s.started) badge("conn", "waiting for the session", "amber");
    else badge("conn", "live", "green");
  } else badge("conn", "replay", "blue");
  const l = s.latest || {};
  setv("latest-seq", l.seq === null || l.seq === undefined ? "-" : String(l.seq), l.seq);
  setv("now-target", fmt(l.angle_deg, 1), l.angle_deg);
  setv("now-measured", fmt(l.measured_deg, 1), l.measured_deg);
  setv("now-phase", l.phase_end === null || l.phase_end === undefined ? "-" : fmt(l.phase_end, 2), l.phase_end);
  badge("now-action", l.action || "", ACTION_COLOUR[l.action] || "grey");
  setv("now-flags", l.flags && l.flags.length ? l.flags.join(", ") : "none", (l.flags || []).join(","));
  const d = s.device || {};
  badge("device-state", d.state || "", STATE_COLOUR[d.state] || "grey");
  badge("policy-state", s.policy ? s.policy.toUpperCase() : "", POLICY_COLOUR[s.policy] || "grey");
  setv("device-faults", d.faults && d.faults.length ? d.faults.join(", ") : "none", (d.faults || []).join(","));
  $("device-faults").className = d.faults && d.faults.some((f) => !/clamp/.test(f)) ? "bad" : "";
  setv("latency-latest", fmt(l.total_ms, 2), l.total_ms);
  drawLatencyTable(s);
  const c = s.counts;
  setv("targets-sent", String(c.sent));
  setv("missed", String(c.missed)); $("missed").className = c.missed ? "bad" : "";
  setv("stale", String(c.stale));
  setv("held", `${c.held} / ${s.holds}`, c.held);
  setv("safe", String(c.safe));
  setv("telemetry", String(c.telemetry));
  const le = Object.entries(s.link_errors || {}).filter(([, v]) => v > 0);
  const leTotal = le.reduce((a, [, v]) => a + v, 0);
  setv("link-errors", le.length ? le.map(([k, v]) => `${k} ${v}`).join(", ") : "0", leTotal);
  $("link-errors").className = leTotal ? "bad" : "";
  setv("events-total", String(s.events_total));
  $("events").innerHTML = s.events.map((e) => {
    const bad = /fault|lost|silent|failed|refused|link_errors|safe_state/.test(e.kind), warn = /hold|stall|backoff/.test(e.kind);
    return `<li class="${bad ? "bad" : warn ? "warn" : ""}"><b>${fmt(e.t_s, 2)} s</b><span class="k">${escapeHtml(e.kind)}</span>${escapeHtml(e.detail)}</li>`;
  }).join("");
  drawAngle(s); drawPhase(s); drawLatency(s); drawEmg(s);
}

function escapeHtml(t) {
  return String(t).replace(/[&<>"]/g, (ch) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[ch]));
}

// ---- live and replay ------------------------------------------------------------------------
// Only the newest update is drawn: messages that arrive while the page is busy are skipped, so a
// slow page (or machine) shows late data for at most one update, never a growing backlog.
let last = null, pending = null;
function drawPending() {
  const m = pending; pending = null;
  if (m === null) return;
  last = JSON.parse(m);
  const t0 = performance.now();
  render(last);
  setv("update-drawn", String(last.update));
  setv("render-ms", (performance.now() - t0).toFixed(1));
}
function live() {
  const es = new EventSource("/stream");
  es.onmessage = (m) => {
    setv("update-received", m.lastEventId);
    const first = pending === null; pending = m.data;
    if (first) setTimeout(drawPending, 0);
  };
  es.onerror = () => { badge("conn", "reconnecting\u2026", "red"); };   // EventSource retries itself
}

function replay(info) {
  $("replay").hidden = false;
  const slider = $("slider"), end = info.duration_s;
  slider.max = String(end);
  $("slider-end").textContent = end.toFixed(1);
  let playing = false, busy = false, want = null;
  const show = (t) => {
    want = t;
    if (busy) return;
    busy = true;
    const asked = want;
    fetch("/snapshot?t=" + asked).then((r) => r.json()).then((s) => {
      busy = false; last = s; render(s); $("slider-time").textContent = asked.toFixed(1);
      setv("slider-time", asked.toFixed(1), asked);
      if (want !== asked) show(want);
    }).catch(() => { busy = false; });
  };
  slider.addEventListener("input", () => show(+slider.value));
  $("play").addEventListener("click", () => {
    playing = !playing;
    $("play").innerHTML = playing ? "&#10074;&#10074; pause" : "&#9654; play";
    if (playing && +slider.value >= end) slider.value = "0";
  });
  setInterval(() => {
    if (!playing) return;
    const t = Math.min(end, +slider.value + 0.1 * +$("speed").value);
    slider.value = String(t); show(t);
    if (t >= end) { playing = false; $("play").innerHTML = "&#9654; play"; }
  }, 100);
  show(Math.min(end, 10));
  slider.value = String(Math.min(end, 10));
}

window.addEventListener("resize", () => { if (last) render(last); });
fetch("/info").then((r) => r.json()).then((info) => (info.mode === "replay" ? replay(info) : live()))
  .catch(() => badge("conn", "no server", "red"));
