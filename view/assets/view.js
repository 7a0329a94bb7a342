// swarm view: draws the arena, the robots and the learning on canvases.
// Live: server-sent events from /events ("state" and "frame"). Replay: one
// document, /replay.json. Plain JavaScript, no library, no build step.
"use strict";

const $ = (id) => document.getElementById(id);
const S = {
  state: null,        // the viewer's state (layout, round, curve, robots, ...)
  layout: null,       // the arena being drawn
  frame: null,        // the frame to draw
  drawnFrame: null,   // the frame last drawn
  trails: new Map(),  // robot -> [[x, y], ...] (live)
  trailLength: 60,
  paused: false,
  follow: null,
  received: 0,
  drawn: 0,
  fpsCount: 0,
  fps: 0,
  fpsMax: 0,
  lastRound: null,
  firstIteration: null,
  rtfSamples: [],     // [wall seconds, simulated seconds]
  replay: null,       // the replay document
  replayStarts: [],   // the first timeline step of each round
  replayTotal: 0,
  pos: 0,             // replay position, steps on the timeline
  playing: true,
  speed: 4,
  view: null,         // smoothed world bounds for unbounded arenas
  arenaRestarts: 0,   // the arena's restarts this page has heard of
  receivedAtRestart: null, // frames received when it heard of the last one
};

const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
const colour = (id) => COLOURS[id % COLOURS.length];

function setStatus(level, text) {
  const el = $("status");
  el.className = "status " + level;
  el.textContent = text;
}

function setText(id, text) {
  const el = $(id);
  if (el.textContent !== String(text)) el.textContent = text;
}

// ---- live ----

function startLive() {
  const events = new EventSource("/events");
  events.addEventListener("state", (e) => onState(JSON.parse(e.data)));
  events.addEventListener("frame", (e) => onFrame(JSON.parse(e.data)));
  events.onerror = () => setStatus("error", "lost the connection to the viewer's server: is swarm view still running? (retrying)");
  events.onopen = () => { if (S.state) setStatus(S.state.status.level, S.state.status.text); };
}

function onState(state) {
  S.state = state;
  if (state.layout) S.layout = state.layout;
  setStatus(state.status.level, state.status.text);
  setText("experiment", state.experiment);
  setText("mode", state.mode === "replay" ? "replay" : "live");
  renderSide();
}

function onFrame(frame) {
  S.received++;
  if (S.paused) return;
  if (frame.round !== S.lastRound) {
    S.trails.clear();
    S.lastRound = frame.round;
  }
  for (const r of frame.robots) {
    if (r.status === "Removed") continue;
    let t = S.trails.get(r.robot);
    if (!t) S.trails.set(r.robot, (t = []));
    t.push([r.x, r.y]);
    while (t.length > Math.max(S.trailLength, 1)) t.shift();
  }
  const now = performance.now() / 1000;
  S.rtfSamples.push([now, frame.round * frame.steps * frame.step_seconds + frame.step * frame.step_seconds]);
  while (S.rtfSamples.length > 2 && now - S.rtfSamples[0][0] > 3) S.rtfSamples.shift();
  S.frame = frame;
}

// ---- replay ----

async function startReplay() {
  $("replay-controls").hidden = false;
  $("ring-panel").hidden = true; // a replay shows the final evaluations: no ring, no faults
  let replay;
  try {
    const response = await fetch("/replay.json");
    if (!response.ok) throw new Error(await response.text());
    replay = await response.json();
  } catch (e) {
    setStatus("error", "cannot load the replay: " + e.message);
    return;
  }
  S.replay = replay;
  let total = 0;
  for (const round of replay.rounds) {
    S.replayStarts.push(total);
    total += round.steps.length;
  }
  S.replayTotal = total;
  S.received = total;
  $("slider").max = Math.max(total - 1, 0);
  const notes = replay.notes.length ? " (" + replay.notes.join("; ") + ")" : "";
  setStatus("ok", `replay of ${replay.dir}: ${replay.rounds.length} evaluations of ${replay.robots} robots${notes}`);
  S.lastTick = performance.now();
}

// The round index and step of a timeline position.
function replayAt(pos) {
  const step = Math.min(Math.max(Math.floor(pos), 0), S.replayTotal - 1);
  let ri = 0;
  while (ri + 1 < S.replayStarts.length && S.replayStarts[ri + 1] <= step) ri++;
  return [ri, step - S.replayStarts[ri]];
}

function replayFrame(ri, k) {
  const round = S.replay.rounds[ri];
  const values = round.steps[k];
  const robots = [];
  for (let i = 0; i < S.replay.robots; i++) {
    const v = values.slice(i * 5, i * 5 + 5);
    robots.push({ robot: i, x: v[0], y: v[1], theta: v[2], ir_sensor: v[3], ir_value: v[4], status: "Active", contact: false, neighbours: [] });
  }
  return { round: round.round, step: k, steps: round.steps.length, step_seconds: S.replay.step_seconds, robots, replay: [ri, k] };
}

function replayTrail(robot) {
  const [ri, k] = S.frame.replay;
  const steps = S.replay.rounds[ri].steps;
  const out = [];
  for (let j = Math.max(0, k - S.trailLength + 1); j <= k; j++) out.push([steps[j][robot * 5], steps[j][robot * 5 + 1]]);
  return out;
}

function tickReplay(now) {
  if (!S.replay || S.replayTotal === 0) return;
  const dt = (now - S.lastTick) / 1000;
  S.lastTick = now;
  if (S.playing && !S.paused) {
    S.pos += (dt / S.replay.step_seconds) * S.speed;
    if (S.pos >= S.replayTotal - 1) {
      S.pos = S.replayTotal - 1;
      setPlaying(false);
    }
    $("slider").value = Math.floor(S.pos);
  }
  const [ri, k] = replayAt(S.pos);
  const current = S.frame && S.frame.replay;
  if (!current || current[0] !== ri || current[1] !== k) {
    S.frame = replayFrame(ri, k);
    S.layout = S.replay.rounds[ri].layout;
  }
  setText("replay-time", `evaluation ${ri + 1} of ${S.replay.rounds.length}, ${(k * S.replay.step_seconds).toFixed(2)} s`);
}

function setPlaying(on) {
  S.playing = on;
  $("play").textContent = on ? "pause" : "play";
}

// ---- drawing ----

function worldBounds(frame) {
  if (S.follow !== null) {
    const r = frame.robots.find((r) => r.robot === S.follow);
    if (r) return [r.x - 0.75, r.y - 0.75, r.x + 0.75, r.y + 0.75];
  }
  const interior = S.layout && S.layout.interior;
  if (interior) {
    const m = 0.06;
    return [interior[0] - m, interior[1] - m, interior[2] + m, interior[3] + m];
  }
  // Unbounded (flocking): follow the robots, smoothly.
  const xs = frame.robots.map((r) => r.x), ys = frame.robots.map((r) => r.y);
  const cx = (Math.min(...xs) + Math.max(...xs)) / 2, cy = (Math.min(...ys) + Math.max(...ys)) / 2;
  const half = Math.max(1, (Math.max(...xs) - Math.min(...xs)) / 2 + 0.5, (Math.max(...ys) - Math.min(...ys)) / 2 + 0.5);
  const target = [cx - half, cy - half, cx + half, cy + half];
  S.view = S.view ? S.view.map((v, i) => v + 0.1 * (target[i] - v)) : target;
  return S.view;
}

function draw() {
  const frame = S.frame;
  const canvas = $("arena");
  const g = canvas.getContext("2d");
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.fillStyle = "#fff";
  g.fillRect(0, 0, canvas.width, canvas.height);
  if (!frame || frame.robots.length === 0) return 0;
  const [x0, y0, x1, y1] = worldBounds(frame);
  const scale = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0));
  // World metres to pixels, y up.
  g.setTransform(scale, 0, 0, -scale, -x0 * scale, y1 * scale);
  const px = 1 / scale;
  if (S.layout && S.layout.interior) {
    const [a, b, c, d] = S.layout.interior;
    g.fillStyle = "#fbfaf5";
    g.fillRect(a, b, c - a, d - b);
  }
  g.fillStyle = "#6b6b6b";
  for (const o of (S.layout && S.layout.obstacles) || []) {
    if (o.Circle) {
      g.beginPath();
      g.arc(o.Circle.x, o.Circle.y, o.Circle.radius, 0, 2 * Math.PI);
      g.fill();
    } else if (o.Box) {
      const b = o.Box;
      g.save();
      g.translate(b.x, b.y);
      g.rotate(b.angle);
      g.fillRect(-b.half_x, -b.half_y, 2 * b.half_x, 2 * b.half_y);
      g.restore();
    }
  }
  const byId = new Map(frame.robots.map((r) => [r.robot, r]));
  // Range and bearing links.
  g.strokeStyle = "rgba(30, 120, 200, 0.25)";
  g.lineWidth = 2 * px;
  for (const r of frame.robots) {
    for (const n of r.neighbours || []) {
      const o = byId.get(n);
      if (o && n > r.robot) {
        g.beginPath();
        g.moveTo(r.x, r.y);
        g.lineTo(o.x, o.y);
        g.stroke();
      }
    }
  }
  // Trails.
  g.lineWidth = 1.5 * px;
  for (const r of frame.robots) {
    const t = S.replay ? replayTrail(r.robot) : S.trails.get(r.robot) || [];
    if (t.length < 2) continue;
    g.strokeStyle = colour(r.robot) + "88";
    g.beginPath();
    g.moveTo(t[0][0], t[0][1]);
    for (const p of t) g.lineTo(p[0], p[1]);
    g.stroke();
  }
  const radius = (S.layout && S.layout.robot_radius) || 0.064;
  const sensors = (S.state && S.state.sensors) || [];
  const lost = new Set(S.state ? lostRobots(S.state) : []);
  let drawn = 0;
  for (const r of frame.robots) {
    if (r.status === "Removed") continue;
    drawn++;
    g.save();
    g.translate(r.x, r.y);
    g.rotate(r.theta);
    g.beginPath();
    g.arc(0, 0, radius, 0, 2 * Math.PI);
    g.fillStyle = r.status === "Active" ? colour(r.robot) : "#c8c8c8";
    g.fill();
    g.lineWidth = (lost.has(r.robot) ? 4 : r.contact ? 3 : 1) * px;
    g.strokeStyle = lost.has(r.robot) ? "#b71c1c" : r.contact ? "#000" : "#333";
    g.stroke();
    // Heading.
    g.beginPath();
    g.moveTo(0, 0);
    g.lineTo(radius, 0);
    g.lineWidth = 2 * px;
    g.strokeStyle = "#fff";
    g.stroke();
    // The most active IR sensor.
    const s = sensors[r.ir_sensor];
    if (s && r.ir_value > 0.02) {
      g.beginPath();
      g.arc(s[0] + 0.02 * Math.cos(s[2]), s[1] + 0.02 * Math.sin(s[2]), 0.012 + 0.02 * r.ir_value, 0, 2 * Math.PI);
      g.fillStyle = `rgba(255, 200, 0, ${0.4 + 0.6 * r.ir_value})`;
      g.fill();
    }
    g.restore();
    // Its number, upright.
    g.save();
    g.translate(r.x, r.y);
    g.scale(px, -px);
    g.fillStyle = "#000";
    g.font = "11px sans-serif";
    g.fillText(String(r.robot), radius * scale + 2, -radius * scale);
    g.restore();
  }
  return drawn;
}

function lostRobots(state) {
  return Object.entries(state.robots).filter(([, r]) => r.seen && !r.alive).map(([id]) => Number(id));
}

function drawCurve() {
  const canvas = $("curve");
  const g = canvas.getContext("2d");
  g.clearRect(0, 0, canvas.width, canvas.height);
  const curve = (S.replay ? S.replay.curve : S.state && S.state.curve) || [];
  if (curve.length === 0) {
    g.fillStyle = "#888";
    g.fillText("no iteration finished yet", 10, 20);
    return;
  }
  const values = curve.flatMap((p) => (p.truth !== null && p.truth !== undefined ? [p.best, p.truth] : [p.best]));
  let lo = Math.min(...values), hi = Math.max(...values);
  if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
  const e0 = 0, e1 = Math.max(curve[curve.length - 1].evaluations, 1);
  const X = (e) => 40 + ((e - e0) / (e1 - e0)) * (canvas.width - 50);
  const Y = (v) => canvas.height - 20 - ((v - lo) / (hi - lo)) * (canvas.height - 30);
  g.strokeStyle = "#999";
  g.strokeRect(40, 10, canvas.width - 50, canvas.height - 30);
  g.fillStyle = "#555";
  g.font = "10px sans-serif";
  g.fillText(hi.toFixed(3), 2, 14);
  g.fillText(lo.toFixed(3), 2, canvas.height - 20);
  g.fillText(`evaluations (${e1})`, canvas.width / 2 - 30, canvas.height - 5);
  g.strokeStyle = "#1f77b4";
  g.lineWidth = 2;
  g.beginPath();
  curve.forEach((p, i) => (i ? g.lineTo(X(p.evaluations), Y(p.best)) : g.moveTo(X(p.evaluations), Y(p.best))));
  g.stroke();
  g.fillStyle = "#d62728";
  for (const p of curve) {
    if (p.truth !== null && p.truth !== undefined) {
      g.beginPath();
      g.arc(X(p.evaluations), Y(p.truth), 3, 0, 2 * Math.PI);
      g.fill();
    }
  }
}

// ---- the side panel ----

function renderSide() {
  const st = S.state;
  if (!st) return;
  const lost = lostRobots(st);
  setText("lost-robots", lost.length ? lost.join(",") : "none");
  const iterations = Object.values(st.robots).filter((r) => r.alive && !r.retired && r.iteration !== null).map((r) => r.iteration);
  let iteration = iterations.length ? Math.min(...iterations) : null;
  if (iteration === null && st.curve.length) iteration = st.curve[st.curve.length - 1].iteration;
  if (iteration !== null) {
    setText("iteration", iteration);
    if (S.firstIteration === null) S.firstIteration = iteration;
    setText("iteration-first", S.firstIteration);
  }
  if (st.curve.length) {
    const p = st.curve[st.curve.length - 1];
    setText("best", `${p.best.toFixed(4)} (${p.samples} samples)`);
  }
  // Robots and the ring.
  const body = $("robots").tBodies[0];
  const rows = Object.entries(st.robots).map(([id, r]) => {
    let label = RING_LABELS[r.ring] || r.ring;
    if (r.ring === "rejoining" && r.rejoin_at !== null) label += ` at iteration ${r.rejoin_at}`;
    if (r.lost > 1) label += ` (lost ${r.lost} times)`;
    const particles = r.particles.join(",");
    const hosted = st.hosting === null ? "?" : r.particles.length ? r.particles.join(" ") : "none";
    return `<tr class="${r.ring}" data-robot="${id}" data-state="${r.ring}" data-particles="${particles}">` +
      `<td><span class="swatch" style="background:${colour(Number(id))}"></span>${id}</td><td>${label}</td><td class="particles">${hosted}</td>` +
      `<td>${r.iteration ?? "-"}</td><td>${r.best === null ? "-" : r.best.toFixed(4)}</td></tr>`;
  });
  const html = rows.join("");
  if (body.innerHTML !== html) body.innerHTML = html;
  setText("ring-summary", ringSummary(st));
  drawRing(st);
  // The arena's restarts, and the frames that came after the last one.
  if (st.arena_restarts > S.arenaRestarts) {
    S.arenaRestarts = st.arena_restarts;
    S.receivedAtRestart = S.received;
  }
  setText("arena-restarts", st.arena_restarts);
  const list = st.happenings.slice().reverse().map((h) => `<li>${h.at.toFixed(1)} s: ${h.text}</li>`).join("");
  if ($("happenings").innerHTML !== list) $("happenings").innerHTML = list;
  // Who can be followed.
  const follow = $("follow");
  const ids = S.frame ? S.frame.robots.map((r) => r.robot) : Object.keys(st.robots).map(Number);
  if (follow.options.length !== ids.length + 1) {
    follow.innerHTML = '<option value="">nobody</option>' + ids.map((i) => `<option value="${i}">robot ${i}</option>`).join("");
    follow.value = S.follow === null ? "" : String(S.follow);
  }
  drawCurve();
}

const RING_LABELS = {
  "not-there-yet": "not there yet",
  "in-ring": "in the ring",
  "lost": "lost",
  "retired": "retired",
  "rejoining": "rejoining",
  "fixed": "fixed controller",
  "follower": "follower",
};

// The particles' hosts: particle -> [robot, its ring state].
function hosts(st) {
  const out = new Map();
  for (const [id, r] of Object.entries(st.robots)) for (const p of r.particles) out.set(p, [Number(id), r.ring]);
  return out;
}

function ringSummary(st) {
  if (st.hosting === null) return "which robot hosts which particles is known with the experiment (swarm view --config FILE)";
  if (st.hosting.coordinator) return `the coordinator hosts all ${st.hosting.coordinator.population} particles`;
  const h = hosts(st);
  const out = [...h.values()].filter(([, ring]) => ring === "retired" || ring === "lost" || ring === "rejoining").length;
  const robots = Object.values(st.robots).filter((r) => r.particles.length).length;
  return `${h.size} particles on ${robots} robots` + (out ? `, ${out} out of the ring` : ", all in the ring");
}

// The ring by particle index, each particle in its host's colour: retired
// particles hollow, a lost host's in red, a rejoining one's dashed. The
// ring's links close over the particles in it.
function drawRing(st) {
  const canvas = $("ring");
  const g = canvas.getContext("2d");
  g.clearRect(0, 0, canvas.width, canvas.height);
  const h = hosts(st);
  const n = h.size;
  g.font = "11px sans-serif";
  g.textAlign = "center";
  g.textBaseline = "middle";
  if (n === 0) {
    g.fillStyle = "#888";
    g.fillText(st.hosting && st.hosting.coordinator ? "the coordinator holds the swarm" : "particles unknown", canvas.width / 2, canvas.height / 2);
    return;
  }
  const cx = canvas.width / 2, cy = canvas.height / 2;
  const dot = Math.max(4, Math.min(9, (Math.PI * (Math.min(cx, cy) - 24)) / n - 1));
  // Room for the dots and their numbers inside the canvas.
  const radius = Math.min(cx, cy) - dot - 16;
  const at = (p) => [cx + radius * Math.sin((2 * Math.PI * p) / n), cy - radius * Math.cos((2 * Math.PI * p) / n)];
  const inRing = (ring) => ring !== "retired" && ring !== "lost" && ring !== "rejoining";
  const members = [...h.keys()].sort((a, b) => a - b).filter((p) => inRing(h.get(p)[1]));
  g.strokeStyle = "#aaa";
  g.lineWidth = 1;
  if (members.length > 1) {
    g.beginPath();
    members.forEach((p, i) => (i ? g.lineTo(...at(p)) : g.moveTo(...at(p))));
    g.closePath();
    g.stroke();
  }
  for (const [p, [robot, ring]] of h) {
    const [x, y] = at(p);
    g.beginPath();
    g.arc(x, y, dot, 0, 2 * Math.PI);
    g.setLineDash(ring === "rejoining" ? [3, 2] : []);
    if (inRing(ring)) {
      g.fillStyle = colour(robot);
      g.fill();
      g.strokeStyle = "#333";
      g.lineWidth = 1;
    } else {
      g.fillStyle = "#fff";
      g.fill();
      g.strokeStyle = ring === "lost" ? "#b71c1c" : ring === "rejoining" ? "#1565c0" : colour(robot);
      g.lineWidth = 2;
    }
    g.stroke();
    g.setLineDash([]);
    const [lx, ly] = [cx + (radius + dot + 7) * Math.sin((2 * Math.PI * p) / n), cy - (radius + dot + 7) * Math.cos((2 * Math.PI * p) / n)];
    g.fillStyle = "#555";
    g.fillText(String(p), lx, ly);
  }
  g.fillStyle = "#444";
  g.fillText(`${members.length} of ${n} in the ring`, cx, cy);
}

function renderFrameFacts(frame) {
  setText("round", S.replay ? `evaluation ${frame.replay[0] + 1} of ${S.replay.rounds.length}` : frame.round);
  setText("step", `${frame.step} of ${frame.steps}`);
  setText("span", `${(frame.steps * frame.step_seconds).toFixed(2)} s (${frame.steps} steps of ${(frame.step_seconds * 1000).toFixed(0)} ms)`);
  if (S.replay) {
    setText("rtf", `${S.speed}x (replay)`);
  } else if (S.rtfSamples.length > 1) {
    const [a, b] = [S.rtfSamples[0], S.rtfSamples[S.rtfSamples.length - 1]];
    if (b[0] > a[0] && b[1] >= a[1]) setText("rtf", `${((b[1] - a[1]) / (b[0] - a[0])).toFixed(1)}x`);
  }
}

// ---- the loop ----

function loop(now) {
  if (S.replay) tickReplay(now);
  if (S.frame && S.frame !== S.drawnFrame) {
    const robots = draw();
    S.drawnFrame = S.frame;
    S.drawn++;
    S.fpsCount++;
    setText("robots-drawn", robots);
    setText("frames-drawn", S.drawn);
    renderFrameFacts(S.frame);
  }
  setText("frames-received", S.received);
  if (S.receivedAtRestart !== null) setText("frames-after-restart", S.received - S.receivedAtRestart);
  requestAnimationFrame(loop);
}

setInterval(() => {
  S.fps = S.fpsCount;
  S.fpsMax = Math.max(S.fpsMax, S.fps);
  S.fpsCount = 0;
  setText("fps", S.fps);
  setText("fps-max", S.fpsMax);
}, 1000);

$("pause").onclick = () => {
  S.paused = !S.paused;
  $("pause").textContent = S.paused ? "resume" : "pause";
};
$("trail").oninput = (e) => {
  S.trailLength = Number(e.target.value);
  setText("trail-value", S.trailLength);
  S.drawnFrame = null;
};
$("follow").onchange = (e) => {
  S.follow = e.target.value === "" ? null : Number(e.target.value);
  S.drawnFrame = null;
};
$("play").onclick = () => setPlaying(!S.playing);
$("speed").onchange = (e) => { S.speed = Number(e.target.value); };
$("slider").oninput = (e) => {
  S.pos = Number(e.target.value);
  setPlaying(false);
};

// A headless browser takes its --dump-dom or --screenshot at the load
// event: `?settle=MS` holds it for MS milliseconds (an image the server
// answers late), so that the page shows what arrived by then;
// `&iteration=N` ends the hold sooner, once the swarm is in iteration N.
const params = new URLSearchParams(location.search);
if (params.has("settle")) {
  const hold = new Image();
  hold.src = "/settle?ms=" + encodeURIComponent(params.get("settle")) +
    (params.has("iteration") ? "&iteration=" + encodeURIComponent(params.get("iteration")) : "");
  hold.style.display = "none";
  document.body.appendChild(hold);
}
if (params.has("follow")) S.follow = Number(params.get("follow"));
if (params.has("trail")) { S.trailLength = Number(params.get("trail")); $("trail").value = S.trailLength; setText("trail-value", S.trailLength); }

fetch("/state.json")
  .then((r) => r.json())
  .then((state) => {
    onState(state);
    if (state.mode === "replay") startReplay().then(renderSide);
    else startLive();
  })
  .catch((e) => setStatus("error", "cannot reach the viewer's server: " + e.message));
requestAnimationFrame(loop);
