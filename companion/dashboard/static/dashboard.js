// companion dashboard page: the server pushes the fleet over a WebSocket (/ws);
// this script only draws what it is sent. Nothing here fetches from elsewhere.
// A value is drawn as current only when the server says so (attitude.current) and the
// push stream itself is alive; otherwise it is blanked and marked.
"use strict";

const SENSORS = ["imu", "accel", "gyro", "mag", "gps", "airspeed", "baro", "ahrs"];
const TRACE_S = 60;
const SERVER_SILENT_MS = 2000;  // the server pushes at least every 0.5 s
const KIND_STYLE = {ahrs: ["#1f6feb", []], virtual: ["#e8590c", []], ekf: ["#2b8a3e", [4, 3]]};

const TRACE_REDRAW_MS = 500;  // the minute-long trace (7 px a second) need not move at 10 Hz
const EVENTS_REDRAW_MS = 1000;  // their "… s ago" ages

const token = new URLSearchParams(location.search).get("token");
const cards = new Map();  // sysid -> {el, parts, trace: {kind: [[t, roll, pitch]]}, lastSeq, data, visible}
let serverNow = 0, lastMessageAt = 0, socket = null, linkToServer = false, order = [];
const dirty = new Set();
let frameQueued = false;
// only cards on screen draw their canvases (a fleet of 80 is mostly scrolled away)
const onScreen = new IntersectionObserver((entries) => {
  for (const e of entries) {
    const card = cards.get(e.target.dataset.sysid);
    card.visible = e.isIntersecting;
    if (card.visible) { card.traceDrawnAt = 0; schedule(card); }
  }
});
// read by the tests and benchmarks/bench_dashboard_web.py
window.__dash = {messages: 0, bytes: 0, points: {}, applyMs: 0, drawMs: 0, frames: 0, lastFleet: null,
  traceCounts: (sysid) => Object.fromEntries(Object.entries(cards.get(sysid).trace).map(([k, v]) => [k, v.length]))};

function connect() {
  const url = new URL("ws", location.href);
  url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
  if (token) url.searchParams.set("token", token);
  socket = new WebSocket(url);
  socket.onopen = () => setServerLink(true, "live");
  socket.onmessage = (event) => {
    window.__dash.bytes += event.data.length;
    const t0 = performance.now();
    apply(JSON.parse(event.data));
    window.__dash.applyMs += performance.now() - t0;
  };
  socket.onclose = () => {
    setServerLink(false, "dashboard server unreachable, reconnecting…");
    setTimeout(connect, 1000);  // re-open the push stream; not a data poll
  };
}

function setServerLink(up, text) {
  linkToServer = up;
  const conn = document.getElementById("conn");
  conn.textContent = text;
  conn.className = "badge " + (up ? "conn-up" : "conn-down");
  conn.dataset.state = up ? "live" : "down";
  for (const card of cards.values()) schedule(card);
}

// the push stream went quiet without closing: nothing on the page is live any more
setInterval(() => {
  if (linkToServer && performance.now() - lastMessageAt > SERVER_SILENT_MS) {
    setServerLink(false, "no updates from the dashboard server");
  } else if (!linkToServer && socket && socket.readyState === WebSocket.OPEN
             && performance.now() - lastMessageAt < SERVER_SILENT_MS) {
    setServerLink(true, "live");
  }
}, 500);

function apply(msg) {
  window.__dash.messages += 1;
  window.__dash.lastFleet = msg.fleet;
  lastMessageAt = performance.now();
  if (!linkToServer) setServerLink(true, "live");
  serverNow = msg.now_s;
  if (msg.type === "full") for (const card of cards.values()) { card.trace = newTrace(); card.lastSeq = 0; }
  const fleet = msg.fleet;
  for (const sysid of fleet.order) {
    const card = cards.get(sysid) || addCard(sysid);
    addTrace(card, msg.trace[sysid] || []);
    card.data = fleet.vehicles[sysid];
    schedule(card);
  }
  if (fleet.order.join() !== order.join()) {
    order = fleet.order.slice();
    const main = document.getElementById("fleet");
    for (const sysid of order) main.appendChild(cards.get(sysid).el);  // moves: worst first
  }
  document.getElementById("empty").hidden = fleet.order.length > 0;
  renderHeader(fleet);
}

function schedule(card) {
  dirty.add(card);
  if (!frameQueued) { frameQueued = true; requestAnimationFrame(frame); }
}

// one frame draws every card that changed since the last one (pushes are coalesced)
function frame() {
  frameQueued = false;
  const t0 = performance.now();
  for (const card of dirty) renderCard(card);
  dirty.clear();
  window.__dash.frames += 1;
  window.__dash.drawMs += performance.now() - t0;
}

function newTrace() { return {ahrs: [], virtual: [], ekf: []}; }

function addTrace(card, points) {
  const counts = window.__dash.points[card.sysid] || (window.__dash.points[card.sysid] = {});
  for (const [t, kind, roll, pitch, seq] of points) {
    if (seq <= card.lastSeq || !(kind in card.trace)) continue;  // already have it
    card.trace[kind].push([t, roll, pitch]);
    card.lastSeq = seq;
    counts[kind] = (counts[kind] || 0) + 1;
  }
  for (const kind in card.trace) {
    const pts = card.trace[kind];
    let drop = 0;
    while (drop < pts.length && pts[drop][0] < serverNow - TRACE_S) drop++;
    if (drop) pts.splice(0, drop);
  }
}

function addCard(sysid) {
  const el = document.getElementById("vehicle-card").content.firstElementChild.cloneNode(true);
  el.dataset.sysid = sysid;
  el.querySelector(".sysid").textContent = sysid;
  const q = (sel) => el.querySelector(sel);
  const parts = {status: q(".status"), link: q(".link"), boot: q(".boot"), att: q(".att"),
                 horizon: q(".horizon"), roll: q(".roll"), pitch: q(".pitch"), heading: q(".heading"),
                 sources: q(".sources"), note: q(".att-note"), sensors: q(".sensors"),
                 trace: q(".trace"), events: q(".events"), tiles: {}};
  const card = {sysid, el, parts, trace: newTrace(), lastSeq: 0, data: null, visible: false,
                traceDrawnAt: 0, eventsDrawnAt: 0, eventsKey: "", horizonKey: ""};
  cards.set(sysid, card);
  document.getElementById("fleet").appendChild(el);
  onScreen.observe(el);
  return card;
}

function renderHeader(fleet) {
  const counts = {};
  for (const v of Object.values(fleet.vehicles)) counts[v.status] = (counts[v.status] || 0) + 1;
  document.getElementById("counts").textContent =
    Object.entries(counts).map(([k, n]) => `${n} ${k}`).join(" · ");
  const rej = Object.values(fleet.rejected).reduce((a, b) => a + b, 0);
  const el = document.getElementById("rejected");
  el.hidden = rej === 0;
  el.textContent = `rejected payloads: ${rej}`;
  el.title = Object.entries(fleet.rejected).map(([k, n]) => `${k}: ${n}`).join("\n");
}

// the push stream gone quiet: every card is shown as stale, whatever it said last
function renderCard(card) {
  const p = card.parts, data = card.data;
  if (!data) return;
  const fed = linkToServer;
  const status = fed ? data.status : (data.status === "offline" ? "offline" : "stale");
  const current = fed && data.attitude.current;
  setData(card.el, "status", status);
  const conn = data.link.connected;
  setData(card.el, "severity", conn === false ? "link" : (data.worst_sensor || "ok"));
  setData(p.status, "status", status);
  setText(p.status, status === "live" ? "LIVE"
    : status === "stale" ? (fed ? `STALE ${fmtAge(data.health_age_s)}` : "STALE (no feed)") : "OFFLINE");
  const linkState = status !== "live" ? "unknown" : conn === true ? "up" : conn === false ? "lost" : "unknown";
  setData(p.link, "link", linkState);
  setText(p.link, linkState === "up" ? "link up" : linkState === "lost"
    ? `link LOST ${data.link.age_s != null ? fmtAge(data.link.age_s) : ""}` : "link ?");
  setText(p.boot, data.time_boot_s != null ? `t_boot ${data.time_boot_s.toFixed(1)} s` : "");
  renderAttitude(card, data, current, status, linkState);
  renderSensors(card, data);
  const now = performance.now();
  const eventsKey = data.events.length + (data.events.length ? data.events[data.events.length - 1].time_boot_s : "");
  if (eventsKey !== card.eventsKey || now - card.eventsDrawnAt > EVENTS_REDRAW_MS) {
    card.eventsKey = eventsKey;
    card.eventsDrawnAt = now;
    renderEvents(card, data);
  }
  if (card.visible && now - card.traceDrawnAt > TRACE_REDRAW_MS) {
    card.traceDrawnAt = now;
    drawTrace(p.trace, card.trace);
  } else if (card.visible && !card.traceTimer) {  // drawn a moment ago: once more, later
    card.traceTimer = setTimeout(() => { card.traceTimer = null; schedule(card); },
                                 TRACE_REDRAW_MS - (now - card.traceDrawnAt));
  }
}

function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
function setData(el, key, value) { if (el.dataset[key] !== value) el.dataset[key] = value; }

function renderAttitude(card, data, current, status, linkState) {
  const p = card.parts, a = data.attitude;
  setData(p.att, "current", String(current));
  const show = (x, digits) => (current && x != null ? x.toFixed(digits) : "–");
  setText(p.roll, show(a.roll_deg, 1));
  setText(p.pitch, show(a.pitch_deg, 1));
  setText(p.heading, show(a.heading_deg, 0));
  const key = current ? `${a.roll_deg},${a.pitch_deg},${a.heading_deg}` : "none";
  if (card.visible && key !== card.horizonKey) { card.horizonKey = key; drawHorizon(p.horizon, current ? a : null); }
  if (!card.visible) card.horizonKey = "";  // redraw when it comes into view
  const sourcesKey = current ? JSON.stringify(a.sources) : "";
  if (sourcesKey === card.sourcesKey && current) return;
  card.sourcesKey = sourcesKey;
  p.sources.replaceChildren();
  if (current) {
    for (const axis of ["roll", "pitch", "heading"]) {
      const src = a.sources[axis] || "?";
      const span = document.createElement("span");
      span.className = "src src-" + axis + (src === "ahrs" ? "" : " not-ahrs");
      span.dataset.source = src;
      span.textContent = `${axis}: ${src}`;
      if (p.sources.childNodes.length) p.sources.append(" · ");
      p.sources.append(span);
    }
    p.note.textContent = "";
  } else {
    p.sources.textContent = "source: –";
    const why = status !== "live" ? `vehicle ${status}` : linkState === "lost" ? "autopilot link lost"
      : a.age_s == null ? "none received" : "attitude stale";
    p.note.textContent = `no current attitude: ${why}` + (a.age_s != null ? ` (last ${fmtAge(a.age_s)} ago)` : "");
  }
}

function renderSensors(card, data) {
  const p = card.parts;
  const names = SENSORS.filter((n) => n in data.sensors)
    .concat(Object.keys(data.sensors).filter((n) => !SENSORS.includes(n)).sort());
  for (const name of names) {
    let tile = p.tiles[name];
    if (!tile) {
      tile = p.tiles[name] = document.createElement("div");
      tile.className = "tile";
      tile.dataset.sensor = name;
      tile.innerHTML = `<span></span><small></small>`;
      tile.firstChild.textContent = name;
      p.sensors.appendChild(tile);
    }
    const s = data.sensors[name];
    setData(tile, "state", s.state);
    setText(tile.lastChild, s.state);
    const conf = s.confidence != null ? ` (confidence ${Math.round(100 * s.confidence)} %)` : "";
    const title = `${name}: ${s.state}${conf}\n${s.reason || "(no reason given)"}`;
    if (tile.title !== title) tile.title = title;
  }
}

function renderEvents(card, data) {
  const ol = card.parts.events;
  const items = data.events.slice(-5).reverse().map((e) => {
    const li = document.createElement("li");
    li.className = "st-" + e.state;
    const tb = e.time_boot_s != null ? `t_boot ${e.time_boot_s.toFixed(1)} s` : "";
    li.textContent = `${e.sensor} → ${e.state}${e.reason ? ": " + e.reason : ""} (${tb}, ${fmtAge(e.age_s)} ago)`;
    return li;
  });
  ol.replaceChildren(...items);
}

function fmtAge(s) {
  if (s == null) return "?";
  return s < 10 ? `${s.toFixed(1)} s` : s < 120 ? `${Math.round(s)} s` : `${Math.round(s / 60)} min`;
}

// ---- drawing ---------------------------------------------------------------------------
function drawHorizon(canvas, att) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
  const r = Math.min(w, h) / 2 - 3, pxPerDeg = r / 40;
  ctx.clearRect(0, 0, w, h);
  ctx.save();
  ctx.translate(w / 2, h / 2);
  ctx.beginPath(); ctx.arc(0, 0, r, 0, 2 * Math.PI); ctx.clip();
  if (!att) {
    ctx.fillStyle = "#d5d7db"; ctx.fillRect(-r, -r, 2 * r, 2 * r);
    ctx.restore();
    ctx.fillStyle = "#666"; ctx.font = "12px system-ui"; ctx.textAlign = "center";
    ctx.fillText("no current", w / 2, h / 2 - 2); ctx.fillText("attitude", w / 2, h / 2 + 13);
    ring(ctx, w, h, r);
    return;
  }
  ctx.save();
  // right wing down (roll > 0) turns the horizon anticlockwise; nose up moves it down
  ctx.rotate(-att.roll_deg * Math.PI / 180);
  ctx.translate(0, att.pitch_deg * pxPerDeg);
  ctx.fillStyle = "#3d8bd9"; ctx.fillRect(-3 * r, -6 * r, 6 * r, 6 * r);
  ctx.fillStyle = "#8b5a2b"; ctx.fillRect(-3 * r, 0, 6 * r, 6 * r);
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(-3 * r, 0); ctx.lineTo(3 * r, 0); ctx.stroke();
  ctx.lineWidth = 1; ctx.font = "9px system-ui"; ctx.fillStyle = "#fff"; ctx.textAlign = "left";
  for (let deg = -30; deg <= 30; deg += 10) {
    if (!deg) continue;
    const y = -deg * pxPerDeg, half = deg % 20 ? r * 0.15 : r * 0.28;
    ctx.beginPath(); ctx.moveTo(-half, y); ctx.lineTo(half, y); ctx.stroke();
    ctx.fillText(String(Math.abs(deg)), half + 3, y + 3);
  }
  ctx.restore();
  ctx.restore();
  // fixed aircraft symbol
  ctx.strokeStyle = "#ffd43b"; ctx.lineWidth = 3;
  ctx.beginPath();
  ctx.moveTo(w / 2 - r * 0.5, h / 2); ctx.lineTo(w / 2 - r * 0.15, h / 2); ctx.lineTo(w / 2, h / 2 + 8);
  ctx.lineTo(w / 2 + r * 0.15, h / 2); ctx.lineTo(w / 2 + r * 0.5, h / 2);
  ctx.stroke();
  ring(ctx, w, h, r);
  if (att.heading_deg != null) {  // heading: a north arrow on the rim + the number below
    const a = -att.heading_deg * Math.PI / 180;
    ctx.fillStyle = "#fff"; ctx.font = "bold 11px system-ui"; ctx.textAlign = "center";
    ctx.fillText("N", w / 2 + (r - 9) * Math.sin(a), h / 2 - (r - 9) * Math.cos(a) + 4);
  }
}

function ring(ctx, w, h, r) {
  ctx.strokeStyle = "#333"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.arc(w / 2, h / 2, r, 0, 2 * Math.PI); ctx.stroke();
}

function drawTrace(canvas, trace) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || canvas.width, h = canvas.clientHeight || canvas.height;
  if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const panels = [["roll", 1, 30], ["pitch", 2, 15]];
  const ph = h / 2, x = (t) => 30 + (w - 34) * (1 - (serverNow - t) / TRACE_S);
  panels.forEach(([name, idx, minSpan], i) => {
    let span = minSpan;
    for (const kind in trace) for (const pt of trace[kind]) span = Math.max(span, Math.abs(pt[idx]));
    span = Math.ceil(span / 10) * 10;
    const top = i * ph, y = (v) => top + ph / 2 - (v / span) * (ph / 2 - 4);
    ctx.strokeStyle = "#ccc"; ctx.lineWidth = 1; ctx.setLineDash([]);
    ctx.beginPath(); ctx.moveTo(30, y(0)); ctx.lineTo(w, y(0)); ctx.stroke();
    ctx.fillStyle = "#555"; ctx.font = "10px system-ui"; ctx.textAlign = "left";
    ctx.fillText(name, 2, top + 11); ctx.fillText(`±${span}°`, 2, top + 23);
    for (const kind in trace) {
      const [color, dash] = KIND_STYLE[kind];
      ctx.strokeStyle = color; ctx.setLineDash(dash); ctx.lineWidth = 1.5;
      ctx.beginPath();
      let prev = null;
      for (const pt of trace[kind]) {
        if (prev === null || pt[0] - prev > 1.0) ctx.moveTo(x(pt[0]), y(pt[idx]));  // gap: no line
        else ctx.lineTo(x(pt[0]), y(pt[idx]));
        prev = pt[0];
      }
      ctx.stroke();
    }
  });
  ctx.setLineDash([]);
  ctx.fillStyle = "#777"; ctx.textAlign = "right"; ctx.fillText("-60 s … now", w - 2, h - 2);
}

connect();
