// clutch_twin bench view: strip charts, program state, safety, diagnostics, operator commands.
// No dependencies (shipped with the package, works offline).  Live: Server-Sent Events from
// /api/events; bag: /api/bag once, then a time slider.  window.viewStats is read by the tests
// and the benchmark (samples received, draws, update latency topic stamp -> drawn).
"use strict";

const COLORS = ["#4fa3ff", "#ff8c42", "#5ed17c", "#e85d75", "#c38bff", "#f2d14b",
                "#3fd6d0", "#ff6fd8", "#a0b4c8", "#9ad14b"];
const stats = window.viewStats = {
  mode: null, connected: false, updates: 0, samples: 0, draws: 0, panels: 0,
  latencies: [], state: null, lastCommand: null, transitions: [],
};
const $ = (id) => document.getElementById(id);
let META = null, TOKEN = "", WINDOW = 30;

// ------------------------------------------------------------------ formatting
function fmt(v) {
  if (!isFinite(v)) return "–";
  const a = Math.abs(v);
  if (a >= 1e6) return (v / 1e6).toFixed(a >= 1e7 ? 1 : 2) + "M";
  if (a >= 1e4) return (v / 1e3).toFixed(1) + "k";
  if (a >= 100) return v.toFixed(0);
  if (a >= 1) return v.toFixed(2);
  if (a < 1e-12) return "0";   // rounding noise and denormals, not a reading
  return v.toPrecision(2);
}
function secondsLabel(t, step) {
  const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  const text = t.toFixed(digits);
  return (parseFloat(text) === 0 ? (0).toFixed(digits) : text) + " s";
}
function niceStep(span, n) {
  const raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}
function lowerBound(arr, x) {
  let lo = 0, hi = arr.length;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (arr[mid] < x) lo = mid + 1; else hi = mid; }
  return lo;
}

// ------------------------------------------------------------------ charts
const series = new Map();   // id -> {t:[], v:[], color, label, stamped, chart, drawnT}
const charts = new Map();   // panel id -> Chart
window.viewSeries = series;

class Chart {
  constructor(panel) {
    this.panel = panel;
    this.el = document.createElement("div");
    this.el.className = "chart";
    this.el.dataset.panel = panel.id;
    const unit = panel.unit ? ` <span class="dim">[${panel.unit}]</span>` : "";
    this.el.innerHTML = `<h3>${escapeHtml(panel.title)}${unit}</h3><canvas></canvas>` +
                        `<div class="legend"></div>`;
    this.canvas = this.el.querySelector("canvas");
    this.legend = this.el.querySelector(".legend");
    this.ids = [];
    this.setSeries(panel.series);
  }
  setSeries(list) {
    this.ids = list.map((s) => s.id);
    this.legend.innerHTML = "";
    list.forEach((s, i) => {
      let entry = series.get(s.id);
      if (!entry) { entry = {t: [], v: []}; series.set(s.id, entry); }
      Object.assign(entry, {label: s.label, stamped: s.stamped, color: COLORS[i % COLORS.length],
                            chart: this});
      const item = document.createElement("span");
      item.innerHTML = `<i style="background:${entry.color}"></i>${escapeHtml(s.label)} ` +
                       `<b class="mono">–</b>`;
      entry.valueEl = item.querySelector("b");
      this.legend.appendChild(item);
    });
  }
  draw(t0, t1, xlabel, origin) {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    const g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const L = 52, R = 8, T = 6, B = 18, pw = w - L - R, ph = h - T - B;
    let lo = Infinity, hi = -Infinity;
    const ranges = this.ids.map((id) => {
      const s = series.get(id);
      const a = Math.max(0, lowerBound(s.t, t0) - 1), b = Math.min(s.t.length, lowerBound(s.t, t1) + 1);
      for (let i = a; i < b; i++) { const v = s.v[i]; if (v < lo) lo = v; if (v > hi) hi = v; }
      return [s, a, b];
    });
    if (!(hi >= lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-9 * Math.max(1, Math.abs(hi))) { const d = Math.max(Math.abs(hi) * 0.05, 1e-3); lo -= d; hi += d; }
    const pad = (hi - lo) * 0.06; lo -= pad; hi += pad;
    const X = (t) => L + (t - t0) / (t1 - t0) * pw, Y = (v) => T + (hi - v) / (hi - lo) * ph;
    g.font = "11px system-ui, sans-serif"; g.fillStyle = "#8391a3"; g.strokeStyle = "#2a323d";
    g.lineWidth = 1; g.textAlign = "right"; g.textBaseline = "middle";
    const ys = niceStep(hi - lo, 4);
    for (let v = Math.ceil(lo / ys) * ys; v <= hi; v += ys) {
      const y = Math.round(Y(v)) + 0.5;
      g.beginPath(); g.moveTo(L, y); g.lineTo(L + pw, y); g.stroke();
      g.fillText(fmt(Math.abs(v) < ys * 1e-6 ? 0 : v), L - 4, y);
    }
    g.textAlign = "center"; g.textBaseline = "top";
    const xs = niceStep(t1 - t0, 6);
    const o = origin === undefined ? 0 : origin;   // ticks at o + k * step
    for (let t = o + Math.ceil((t0 - o) / xs - 1e-9) * xs; t <= t1 + 1e-9; t += xs) {
      const x = Math.round(X(t)) + 0.5;
      g.beginPath(); g.moveTo(x, T); g.lineTo(x, T + ph); g.stroke();
      g.fillText(xlabel(t, xs), x, T + ph + 3);
    }
    g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
    g.lineWidth = 1.5;
    for (const [s, a, b] of ranges) {
      if (b - a < 1) continue;
      g.strokeStyle = s.color; g.beginPath();
      g.moveTo(X(s.t[a]), Y(s.v[a]));
      for (let i = a + 1; i < b; i++) g.lineTo(X(s.t[i]), Y(s.v[i]));
      g.stroke();
    }
    g.restore();
    for (const [s] of ranges) {
      const i = lowerBound(s.t, t1 + 1e-9) - 1;
      s.valueEl.textContent = i >= 0 && s.t[i] >= t0 ? fmt(s.v[i]) : "–";
    }
  }
}

function setPanels(panels) {
  const root = $("charts");
  const seen = new Set();
  for (const p of panels) {
    seen.add(p.id);
    let ch = charts.get(p.id);
    if (!ch) { ch = new Chart(p); charts.set(p.id, ch); }
    else ch.setSeries(p.series);
    root.appendChild(ch.el);   // re-append keeps the server's order
  }
  for (const [id, ch] of charts) if (!seen.has(id)) { ch.el.remove(); charts.delete(id); }
  const empty = root.querySelector(".empty");
  if (empty) empty.remove();
  if (!charts.size) root.innerHTML = `<div class="empty">waiting for bench topics…</div>`;
  stats.panels = charts.size;
}

function addPoints(points, trimBefore) {
  for (const id in points) {
    let s = series.get(id);
    if (!s) { s = {t: [], v: []}; series.set(id, s); }
    const [ts, vs] = points[id];
    for (let i = 0; i < ts.length; i++) {
      if (s.t.length && ts[i] <= s.t[s.t.length - 1]) {
        if (ts[i] === s.t[s.t.length - 1]) continue;
        if (ts[i] < s.t[s.t.length - 1] - 1) { s.t = []; s.v = []; }   // stamps restarted
        else continue;
      }
      s.t.push(ts[i]); s.v.push(vs[i]);
    }
    stats.samples += ts.length;
    if (trimBefore !== undefined && s.t.length && s.t[0] < trimBefore - 5) {
      const k = lowerBound(s.t, trimBefore);
      s.t.splice(0, k); s.v.splice(0, k);
    }
  }
}

function drawAll(t0, t1, xlabel, origin) {
  for (const ch of charts.values()) if (ch.el.isConnected) ch.draw(t0, t1, xlabel, origin);
  stats.draws++;
}

const drawnStamp = new Map();   // topic -> newest stamp drawn
function recordLatency() {
  // one figure per topic and draw: now - the newest header stamp of the topic drawn
  const now = (performance.timeOrigin + performance.now()) / 1000;
  const newest = new Map();
  for (const [id, s] of series) {
    if (!s.stamped || !s.t.length) continue;
    const topic = id.slice(0, id.lastIndexOf(":"));
    const last = s.t[s.t.length - 1];
    if (!(newest.get(topic) >= last)) newest.set(topic, last);
  }
  for (const [topic, last] of newest) {
    const before = drawnStamp.get(topic);
    if (before !== undefined && last > before) {
      stats.latencies.push(now - last);
      if (stats.latencies.length > 4000) stats.latencies.splice(0, 2000);
    }
    drawnStamp.set(topic, last);
  }
}

// ------------------------------------------------------------------ state
function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;",
                                                     '"': "&quot;", "'": "&#39;"}[c]));
}

function showState(st) {
  const prog = st.program;
  const state = prog ? prog.state : "idle";
  stats.state = state;
  const el = $("program-state");
  el.textContent = state; el.className = "state " + state;
  $("program-name").textContent = prog ? (prog.name || "(no program)") : "no controller status yet";
  $("program-step").textContent = prog && prog.step !== "" && prog.step !== "-1"
    ? `${prog.step}: ${prog.step_name}` : "—";
  $("program-reason").textContent = (prog && prog.reason) || "—";
  const es = $("estop-state");
  if (!st.estop) { es.textContent = "no message"; es.className = "badge"; }
  else if (st.estop.active) { es.textContent = "ACTIVE"; es.className = "badge err"; }
  else { es.textContent = "released"; es.className = "badge ok"; }
  const trips = Object.entries(st.trips || {});
  const diagTrips = Object.values(st.diagnostics || {}).filter((d) => d.level >= 2);
  const ts = $("trip-summary");
  if (trips.length) { ts.textContent = `${trips.length} trip(s)`; ts.className = "badge err"; }
  else if (diagTrips.length) { ts.textContent = "diagnostics ERROR"; ts.className = "badge err"; }
  else { ts.textContent = "no trip"; ts.className = "badge ok"; }
  $("trips").innerHTML = trips.map(([who, t]) =>
    `<li>${escapeHtml(who)}: ${escapeHtml(t.reason)}</li>`).join("");
  const diags = Object.entries(st.diagnostics || {});
  $("diagnostics").innerHTML = diags.length ? "<tbody>" + diags.map(([name, d]) => {
    const vals = Object.entries(d.values || {}).map(([k, v]) => `${escapeHtml(k)}=${escapeHtml(v)}`).join(" ");
    return `<tr><td><span class="lvl l${d.level}"></span></td><td title="${escapeHtml(name)}">${escapeHtml(name)}</td>` +
           `<td title="${escapeHtml(d.message)}">${escapeHtml(d.message)}</td></tr>` +
           (vals ? `<tr><td></td><td colspan="2" class="vals" title="${vals}">${vals}</td></tr>` : "");
  }).join("") + "</tbody>" : `<tbody><tr><td class="dim">no /diagnostics received</td></tr></tbody>`;
}

// the same rules as clutch_twin/view/panels.py BenchState, for a bag's events
function emptyState() { return {program: null, trips: {}, estop: null, diagnostics: {}}; }
function applyEvent(st, ev) {
  if (ev.kind === "status") {
    const d = ev.data, values = d.values || {};
    if ("step" in values || d.hardware_id === "controller" || d.hardware_id === "") {
      st.program = {name: d.name, level: d.level, state: values.state || d.message,
                    step: values.step || "", step_name: values.step_name || "",
                    reason: values.reason || "", t: ev.t};
    } else {
      st.trips[d.hardware_id] = {reason: values.reason || d.message, t: ev.t};
    }
  } else if (ev.kind === "estop") {
    st.estop = {active: ev.data, t: ev.t};
    if (!ev.data) st.trips = {};
  } else if (ev.kind === "diagnostics") {
    for (const d of ev.data) st.diagnostics[d.name || d.hardware_id] = Object.assign({t: ev.t}, d);
  }
}

// ------------------------------------------------------------------ commands
function setupCommands(enabled) {
  const buttons = ["btn-start", "btn-abort", "btn-estop", "btn-release"];
  const actions = {"btn-start": "start", "btn-abort": "abort", "btn-estop": "estop",
                   "btn-release": "release"};
  const tokenEl = $("token");
  if (!enabled) {
    for (const b of buttons) $(b).title = "commands are disabled (start the view with --allow-commands)";
    $("command-result").textContent = "read-only view (commands disabled)";
    return;
  }
  const m = /(?:^#|&)token=([^&]+)/.exec(location.hash);
  if (m) {
    TOKEN = decodeURIComponent(m[1]);
    sessionStorage.setItem("clutch_twin_token", TOKEN);
    history.replaceState(null, "", location.pathname + location.search);
  } else {
    TOKEN = sessionStorage.getItem("clutch_twin_token") || "";
  }
  tokenEl.disabled = false; tokenEl.value = TOKEN;
  tokenEl.addEventListener("input", () => { TOKEN = tokenEl.value.trim(); sessionStorage.setItem("clutch_twin_token", TOKEN); });
  for (const b of buttons) {
    $(b).disabled = false;
    $(b).addEventListener("click", () => sendCommand(actions[b]));
  }
  $("command-result").textContent = TOKEN ? "commands enabled" : "enter the token printed by clutch-twin view";
}

async function sendCommand(action) {
  const out = $("command-result");
  out.textContent = `${action}…`;
  try {
    const r = await fetch("/api/command", {method: "POST", cache: "no-store",
      headers: {"Content-Type": "application/json", "Authorization": "Bearer " + TOKEN},
      body: JSON.stringify({action})});
    const body = await r.json();
    stats.lastCommand = {action, status: r.status, ok: !!body.ok, message: body.message};
    out.textContent = `${action}: ${r.status === 200 ? "" : "HTTP " + r.status + " "}${body.message}`;
    out.className = "mono " + (r.status === 200 ? "dim" : "err-text");
  } catch (e) {
    stats.lastCommand = {action, status: 0, ok: false, message: String(e)};
    out.textContent = `${action}: ${e}`;
  }
}

// ------------------------------------------------------------------ live
function startLive() {
  $("mode").textContent = "LIVE"; $("mode").className = "badge ok";
  $("source").textContent = `namespace ${META.namespace}`;
  let offset = 0, dirty = false, lastDraw = 0, lastState = null;
  const es = new EventSource("/api/events");
  const conn = $("conn");
  es.onopen = () => { stats.connected = true; conn.textContent = "connected"; conn.className = "badge ok"; };
  es.onerror = () => { stats.connected = false; conn.textContent = "reconnecting"; conn.className = "badge warn"; };
  es.onmessage = (e) => {
    const u = JSON.parse(e.data);
    stats.updates++;
    offset = u.now - Date.now() / 1000;
    if (u.panels) setPanels(u.panels);
    if (u.points) { addPoints(u.points, u.now - WINDOW); dirty = true; }
    const snapshotState = u.state && u.state.program ? u.state.program.state : null;
    // every program state in order: the snapshot's, then the transitions the server saw
    for (const s of u.snapshot ? (snapshotState ? [snapshotState] : []) : u.transitions || []) {
      if (stats.transitions[stats.transitions.length - 1] !== s) stats.transitions.push(s);
    }
    if (u.state) { lastState = u.state; showState(u.state); }
  };
  const xlabel = (t, step) => secondsLabel(t - (Date.now() / 1000 + offset), step);
  function frame(ts) {
    if (dirty || ts - lastDraw > 100) {
      const t1 = Date.now() / 1000 + offset;
      drawAll(t1 - Math.min(WINDOW, 20), t1, xlabel, t1);   // ticks at 0, -5 s, ... from now
      if (dirty) recordLatency();
      dirty = false; lastDraw = ts;
    }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);
  if (!lastState) showState(emptyState());
}

// ------------------------------------------------------------------ bag
async function startBag() {
  $("mode").textContent = "BAG"; $("mode").className = "badge warn";
  $("source").textContent = META.bag;
  $("bagbar").hidden = false;
  $("operator-card").hidden = true;   // a bag has no bench to command
  const r = await fetch("/api/bag");
  const bag = await r.json();
  stats.connected = true; $("conn").textContent = "loaded"; $("conn").className = "badge ok";
  setPanels(bag.panels);
  addPoints(bag.points);
  const slider = $("slider"), label = $("bag-time");
  slider.max = String(Math.max(bag.duration, 0.001));
  let playing = false, last = 0;
  const span = Math.min(20, Math.max(bag.duration, 1));
  const render = () => {
    const t = parseFloat(slider.value);
    label.textContent = t.toFixed(3) + " s";
    const st = emptyState();
    for (const ev of bag.events) { if (ev.t > t + 1e-9) break; applyEvent(st, ev); }
    showState(st);
    const t0 = Math.max(0, t - span);
    drawAll(t0, Math.max(t, t0 + span), secondsLabel);
  };
  stats.bag = {duration: bag.duration, render};
  slider.addEventListener("input", render);
  $("play").addEventListener("click", () => {
    playing = !playing; $("play").textContent = playing ? "❚❚" : "▶"; last = performance.now();
    if (playing && parseFloat(slider.value) >= bag.duration) slider.value = "0";
  });
  function frame(ts) {
    if (playing) {
      const t = Math.min(bag.duration, parseFloat(slider.value) + (ts - last) / 1000 * parseFloat($("speed").value));
      slider.value = String(t); render();
      if (t >= bag.duration) { playing = false; $("play").textContent = "▶"; }
    }
    last = ts;
    requestAnimationFrame(frame);
  }
  render();
  requestAnimationFrame(frame);
}

async function main() {
  META = await (await fetch("/api/meta")).json();
  WINDOW = META.window || 30;
  stats.mode = META.mode;
  setupCommands(META.commands);
  setPanels([]);
  if (META.mode === "bag") await startBag(); else startLive();
}
main().catch((e) => { $("conn").textContent = "error: " + e; $("conn").className = "badge err"; });
