// twinnav dashboard: draws the states the server pushes, sends teleop keys and buttons back.
// Protocol: see src/twinnav/dashboard/protocol.py. Colours follow twinnav.sim.render (the
// paper's figures): obstacles red within 1.5 m of the robot, green beyond.
"use strict";

const KEYS = {
  a: "forward-left", f: "forward", w: "forward-right",
  l: "turn left", s: "stop human input (hand back)", r: "turn right",
  d: "backward-left", b: "backward", z: "backward-right",
};
const REPEAT_MS = 100;  // a held key is re-sent every 100 ms: the control period
const RECONNECT_MS = 1000;
const CANVAS_W = 900;  // [px] drawing width; CSS scales it to the page
const MARGIN = 14;  // [px]
const ROBOT_RADIUS = 0.35;  // [m] drawn body, as twinnav.sim.render
const COLLISION_DISTANCE = 0.7;  // [m] drawn as a thin ring
const C = {
  floor: "rgb(250,250,246)", wall: "rgb(40,40,40)", ray: "rgba(150,190,235,0.45)",
  green: "rgb(60,170,75)", red: "rgb(215,50,45)", robot: "rgb(30,80,200)",
  goal: "rgb(240,180,0)", goalEdge: "rgb(120,90,0)", trail: "rgb(90,120,220)",
  path: "rgb(170,60,200)", ghost: "rgb(160,160,160)", ring: "rgb(120,120,200)",
};

const token = new URLSearchParams(location.search).get("token");
const $ = (id) => document.getElementById(id);
const canvas = $("world");
const ctx = canvas.getContext("2d");
let ws = null;
let state = null;
let frames = 0;
let refused = false;
let held = null;
let repeatTimer = null;
let nextId = 1;

// -- connection ------------------------------------------------------------------------------

function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const q = token ? "?token=" + encodeURIComponent(token) : "";
  ws = new WebSocket(proto + "//" + location.host + "/ws" + q);
  ws.onopen = () => setConn(token ? "connected" : "connected, view and emergency stop only (no token)", false);
  ws.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) { return; }
    if (msg.type === "state") onState(msg.state);
    else if (msg.type === "error" || msg.type === "warning") addLog(msg.type, msg.message);
    else if (msg.type === "ok" && msg.action !== "key") addLog("ok", msg.action + ": done");
  };
  ws.onclose = (ev) => {
    stopRepeat();
    if (ev.code === 1008) {
      refused = true;
      setConn("refused: wrong or missing token", true);
      setMode("DISCONNECTED", "the server refused this page (token)");
      return;
    }
    if (ev.code === 1013) {  // the server has as many pages as it serves: wait, then retry
      setConn("too many pages open (at most 8); retrying...", true);
      setMode("DISCONNECTED", "the server is full: close another dashboard page");
      setTimeout(connect, 5 * RECONNECT_MS);
      return;
    }
    if (state && state.outcome) {  // the mission is over: its outcome stays on the page
      setConn("mission over: the twin closed the connection", false);
      if (!refused) setTimeout(connect, 5 * RECONNECT_MS);  // a next mission may come
      return;
    }
    setConn("disconnected; retrying...", true);
    setMode("DISCONNECTED", "no connection to the twin");
    if (!refused) setTimeout(connect, RECONNECT_MS);
  };
}

function send(type, extra) {
  if (!ws || ws.readyState !== WebSocket.OPEN) {
    addLog("error", "not connected: " + type + " not sent");
    return false;
  }
  const msg = Object.assign({ type: type, id: nextId++ }, extra || {});
  if (token) msg.token = token;
  ws.send(JSON.stringify(msg));
  return true;
}

function setConn(text, bad) {
  const el = $("conn");
  el.textContent = text;
  el.classList.toggle("bad", !!bad);
}

function addLog(kind, text) {
  const li = document.createElement("li");
  li.className = kind;
  li.textContent = new Date().toLocaleTimeString() + "  " + text;
  const log = $("log");
  log.prepend(li);
  while (log.children.length > 30) log.lastChild.remove();
}

// -- keys and buttons ------------------------------------------------------------------------

function humanEnabled() {
  return !!(state && state.human && state.human.web && state.human.enabled);
}

function sendKey(k) {
  send("key", { key: k });
}

function startKey(k) {
  sendKey(k);  // always sent: the server says why when keys are off
  if (k === "s" || !humanEnabled()) return;
  stopRepeat();
  held = k;
  padButton(k, true);
  repeatTimer = setInterval(() => {
    if (humanEnabled()) sendKey(held); else stopRepeat();
  }, REPEAT_MS);
}

function stopRepeat() {
  if (repeatTimer !== null) clearInterval(repeatTimer);
  repeatTimer = null;
  if (held) padButton(held, false);
  held = null;
}

function padButton(k, on) {
  const b = document.querySelector('#pad button[data-key="' + k + '"]');
  if (b) b.classList.toggle("held", on);
}

function estop() {
  stopRepeat();
  send("estop");
}

document.addEventListener("keydown", (e) => {
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  if (e.key === "Escape") { e.preventDefault(); estop(); return; }
  const k = e.key.length === 1 ? e.key.toLowerCase() : "";
  if (!(k in KEYS)) return;
  e.preventDefault();
  if (e.repeat) return;  // our own timer repeats, at the control rate
  startKey(k);
});
document.addEventListener("keyup", (e) => {
  if (held && e.key.toLowerCase() === held) stopRepeat();
});
window.addEventListener("blur", stopRepeat);

for (const b of document.querySelectorAll("#pad button")) {
  b.addEventListener("pointerdown", (e) => { e.preventDefault(); startKey(b.dataset.key); });
  b.addEventListener("pointerup", stopRepeat);
  b.addEventListener("pointerleave", stopRepeat);
}
$("estop").addEventListener("click", estop);
$("release").addEventListener("click", () => send("release"));
$("take-over").addEventListener("click", () => send("take_over"));
$("hand-back").addEventListener("click", () => { stopRepeat(); send("hand_back"); });

// -- panels ----------------------------------------------------------------------------------

function setMode(mode, reason) {
  const el = $("mode");
  el.textContent = mode;
  el.dataset.mode = mode;
  el.className = "mode mode-" + mode;
  $("reason").textContent = reason || "";
}

function num(v, digits, unit) {
  if (v === null || v === undefined) return "-";
  return Number(v).toFixed(digits) + (unit ? " " + unit : "");
}

function fill(dl, rows) {
  dl.replaceChildren();
  for (const [k, v] of rows) {
    const dt = document.createElement("dt");
    dt.textContent = k;
    const dd = document.createElement("dd");
    dd.textContent = v;
    dl.append(dt, dd);
  }
}

function onState(s) {
  state = s;
  frames += 1;
  $("frames").textContent = String(frames);
  $("seq").textContent = String(s.seq);
  document.body.dataset.frames = String(frames);
  setMode(s.badge || s.mode, s.reason);
  $("estop-banner").hidden = !s.estop;
  showOutcome(s.outcome);

  const h = s.human;
  const on = humanEnabled();
  const tag = $("teleop-state");
  tag.textContent = !h ? "no operator" : !h.web ? h.kind : on ? (h.engaged ? "you drive" : "ready") : "off";
  tag.className = "tag" + (on ? " on" : " off");
  $("pad").className = "pad" + (on ? "" : " off");
  if (!on) stopRepeat();
  $("handback").hidden = !(h && on && h.can_hand_back);

  const r = s.retrain || {};
  $("rt-title").textContent = r.active ? "#" + r.number + " running" :
    r.number ? "#" + r.number + " " + (r.success ? "validated" : "failed") : "none yet";
  let frac = 0;
  if (r.active) {
    const used = r.budget_used !== null && r.budget_used !== undefined ? r.budget_used :
      r.episodes / Math.max(1, r.max_episodes || 1);
    frac = Math.max(used, (r.seconds || 0) / Math.max(1e-9, r.max_seconds || 1));
  } else if (r.number) frac = 1;
  $("rt-bar").style.width = Math.min(100, 100 * frac).toFixed(1) + "%";
  const rows = r.active ? [
    ["episodes", r.episodes + " / " + r.max_episodes],
    ["last return", num(r.last_return, 1) + (r.last_outcome ? " (" + r.last_outcome + ")" : "")],
    ["successes", String(r.successes)],
    ["updates", String(r.updates)],
    ["seconds", num(r.seconds, 1) + " / " + num(r.max_seconds, 0) + " s"],
    ["virtual episode", s.twin && s.twin.episode !== null ? String(s.twin.episode) : "-"],
  ] : r.number ? [
    ["episodes", String(r.episodes)],
    ["updates", String(r.updates)],
    ["seconds", num(r.seconds, 1, "s")],
    ["result", r.result],
    ["human steps", String(r.human_steps)],
  ] : [["", "the policy has not needed one"]];
  fill($("rt"), rows);

  const m = s.metrics || {};
  fill($("mission"), [
    ["who drives", s.driver],
    ["mission clock", num(m.clock, 1, "s")],
    ["travel", (m.travel_steps ?? "-") + " steps, " + num(m.travel_time, 1, "s")],
    ["retrainings", String(m.retrainings)],
    ["min clearance (twin)", num(m.min_clearance, 2, "m")],
    ["command v, \u03c9", num(s.command[0], 2) + " m/s, " + num(s.command[1], 2) + " rad/s"],
    ["human steps", h ? String(h.steps) : "-"],
    ["method", s.method],
  ]);
  draw(s);
}

function showOutcome(o) {
  const el = $("outcome");
  el.hidden = !o;
  if (!o) return;
  el.dataset.result = o.result;
  el.textContent = "MISSION OVER: " + String(o.result).toUpperCase() +
    " \u00b7 mission " + num(o.mission_time, 1, "s") + ", travel " + num(o.travel_time, 1, "s") +
    " \u00b7 " + o.retrainings + (o.retrainings === 1 ? " retraining" : " retrainings") +
    ", " + o.human_steps + " human steps \u00b7 min clearance " + num(o.min_clearance, 2, "m");
}

// -- the top-down view, as the paper's figures -------------------------------------------------

function draw(s) {
  const [aw, ah] = s.arena;
  const scale = (CANVAS_W - 2 * MARGIN) / aw;  // [px/m]
  const hpx = Math.round(ah * scale + 2 * MARGIN);
  if (canvas.width !== CANVAS_W || canvas.height !== hpx) {
    canvas.width = CANVAS_W;
    canvas.height = hpx;
  }
  const X = (x) => MARGIN + x * scale;
  const Y = (y) => MARGIN + (ah - y) * scale;  // world y up, canvas y down
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = C.floor;
  ctx.fillRect(X(0), Y(ah), aw * scale, ah * scale);
  ctx.strokeStyle = C.wall;
  ctx.lineWidth = 3;
  ctx.strokeRect(X(0), Y(ah), aw * scale, ah * scale);
  // 1 m grid, faint
  ctx.strokeStyle = "rgba(0,0,0,0.05)";
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (let x = 1; x < aw; x++) { ctx.moveTo(X(x), Y(0)); ctx.lineTo(X(x), Y(ah)); }
  for (let y = 1; y < ah; y++) { ctx.moveTo(X(0), Y(y)); ctx.lineTo(X(aw), Y(y)); }
  ctx.stroke();

  const robot = s.robot;
  if (robot && s.scan.length) {  // the raw scan, as rays from the physical robot
    ctx.strokeStyle = C.ray;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (const [x, y] of s.scan) { ctx.moveTo(X(robot.x), Y(robot.y)); ctx.lineTo(X(x), Y(y)); }
    ctx.stroke();
    ctx.fillStyle = "rgb(80,130,200)";
    for (const [x, y] of s.scan) ctx.fillRect(X(x) - 1, Y(y) - 1, 2, 2);
  }
  for (const ob of s.obstacles) {
    ctx.fillStyle = ob.near ? C.red : C.green;
    ctx.beginPath();
    if (ob.kind === "box") {
      ob.points.forEach(([x, y], i) => (i ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
      ctx.closePath();
      ctx.fill();
    } else {
      ctx.arc(X(ob.x), Y(ob.y), ob.r * scale, 0, 2 * Math.PI);
      ctx.fill();
      if (ob.moving) { ctx.strokeStyle = "#000"; ctx.lineWidth = 1.5; ctx.stroke(); }
    }
  }
  polyline(s.trail, C.trail, 2, [], X, Y);
  polyline(s.path, C.path, 2.5, [6, 4], X, Y);
  if (s.goal) star(X(s.goal[0]), Y(s.goal[1]), 0.45 * scale);
  const twin = s.twin;
  const ghost = twin && twin.retraining && robot;
  if (ghost) drawRobot(robot, C.ghost, false, X, Y, scale);
  const shown = twin || robot;
  if (shown) drawRobot(shown, C.robot, true, X, Y, scale);
  if (ghost) {  // the halted physical robot's outline stays visible under the virtual one
    ctx.strokeStyle = "rgb(90,90,90)";
    ctx.lineWidth = 1.5;
    ctx.setLineDash([4, 3]);
    ctx.beginPath();
    ctx.arc(X(robot.x), Y(robot.y), ROBOT_RADIUS * scale, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.setLineDash([]);
  }

  const lines = [
    s.mode + (twin && twin.retraining ? " \u2014 the virtual robot in the retraining world" : ""),
    "t = " + num(s.metrics.clock, 1, "s") + "   driver: " + s.driver,
  ];
  ctx.font = "600 15px system-ui, sans-serif";
  const wide = Math.max(...lines.map((t) => ctx.measureText(t).width)) + 16;
  ctx.fillStyle = "rgba(255,255,255,0.85)";
  ctx.fillRect(MARGIN + 3, MARGIN + 3, wide, 42);
  ctx.fillStyle = "rgba(20,20,20,0.9)";
  ctx.fillText(lines[0], MARGIN + 10, MARGIN + 20);
  ctx.font = "13px system-ui, sans-serif";
  ctx.fillText(lines[1], MARGIN + 10, MARGIN + 38);
  if (s.estop) {
    ctx.strokeStyle = C.red;
    ctx.lineWidth = 8;
    ctx.strokeRect(4, 4, canvas.width - 8, canvas.height - 8);
    ctx.font = "800 34px system-ui, sans-serif";
    ctx.fillStyle = C.red;
    ctx.textAlign = "center";
    ctx.fillText("EMERGENCY STOP", canvas.width / 2, MARGIN + 48);
    ctx.textAlign = "start";
  }
}

function polyline(pts, colour, width, dash, X, Y) {
  if (!pts || pts.length < 2) return;
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.setLineDash(dash);
  ctx.beginPath();
  pts.forEach(([x, y], i) => (i ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
  ctx.stroke();
  ctx.setLineDash([]);
}

function star(cx, cy, size) {
  ctx.beginPath();
  for (let k = 0; k < 10; k++) {
    const r = k % 2 === 0 ? size : size * 0.45;
    const a = -Math.PI / 2 + (k * Math.PI) / 5;
    const x = cx + r * Math.cos(a), y = cy + r * Math.sin(a);
    k ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
  }
  ctx.closePath();
  ctx.fillStyle = C.goal;
  ctx.fill();
  ctx.strokeStyle = C.goalEdge;
  ctx.lineWidth = 1;
  ctx.stroke();
}

function drawRobot(p, colour, ring, X, Y, scale) {
  const cx = X(p.x), cy = Y(p.y), r = ROBOT_RADIUS * scale;
  if (ring) {
    ctx.strokeStyle = C.ring;
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.arc(cx, cy, COLLISION_DISTANCE * scale, 0, 2 * Math.PI);
    ctx.stroke();
  }
  ctx.fillStyle = colour;
  ctx.beginPath();
  ctx.arc(cx, cy, r, 0, 2 * Math.PI);
  ctx.fill();
  ctx.strokeStyle = "#fff";
  ctx.lineWidth = 3;
  ctx.beginPath();
  ctx.moveTo(cx, cy);
  ctx.lineTo(X(p.x + 1.2 * ROBOT_RADIUS * Math.cos(p.yaw)), Y(p.y + 1.2 * ROBOT_RADIUS * Math.sin(p.yaw)));
  ctx.stroke();
}

connect();
