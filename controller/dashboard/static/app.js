// graspcell dashboard: one card per cell, fed by the server's event stream (/api/events); the
// buttons POST the contract's commands to /api/cells/CELL/cmd and show the cell's reply.
// Plain DOM and SVG, no library: the page works with no internet.
"use strict";

const STATE = "graspcell.state/1", ATTEMPT = "graspcell.attempt/1", SUMMARY = "graspcell.summary/1",
      PRESENCE = "graspcell.presence/1", FRAME = "graspcell.frame/1", QUALITY = "graspcell.quality/1",
      VERIFY = "graspcell.verify/1", DEPTH = "graspcell.depth/1", DASHBOARD = "graspcell.dashboard/1";
const KEPT = 300, KEPT_FRAMES = 100;   // attempts (strip, plot, timeline) and their frames kept per card
// where each state of the pick cycle sits in the diagram (viewBox 560 x 290); the edges come from
// the machine's declaration (/api/machine), so a new transition shows without touching this. push
// sits low, off reset's row: plan -> push runs between place and verify, and reset <-> fault clear of it
const LAYOUT = { idle: [45, 40], observe: [150, 40], plan: [255, 40], approach: [360, 40], close: [480, 40],
                 lift: [480, 125], verify: [360, 125], place: [255, 125], paused: [150, 125], done: [45, 125],
                 reset: [255, 210], fault: [480, 210], push: [400, 270] };
const BOX = [80, 26];
const SVG = "http://www.w3.org/2000/svg";
const cells = new Map();
let machine = { states: [], transitions: [] }, options = { grippers: [], policies: [] };
// bus message -> DOM update, for benchmarks/dashboard.py: [kind, seq, message t, applied t, painted t]
// (unix seconds; the message's t is when the cell published it)
window.graspcellTimings = [];
function timed(kind, m) {
  const timing = [kind, m.seq, m.t, now_s(), null];
  window.graspcellTimings.push(timing);
  if (window.graspcellTimings.length > 5000) window.graspcellTimings.shift();
  requestAnimationFrame(() => { timing[4] = now_s(); });
}

function now_s() { return (performance.timeOrigin + performance.now()) / 1000; }
function el(parent, sel) { return parent.querySelector(sel); }
function svg(tag, attrs, parent) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}
function fmt(x, digits) { return typeof x === "number" && isFinite(x) ? x.toFixed(digits) : "—"; }

// ---------------------------------------------------------------- a cell's card
function card(name) {
  let c = cells.get(name);
  if (c) return c;
  const node = document.getElementById("card").content.firstElementChild.cloneNode(true);
  node.dataset.cell = name;
  el(node, ".name").textContent = name;
  c = { name, node, attempts: [], transitions: [], frame: null, quality: null, lastState: null, trialEnds: new Map(),
        frames: new Map(), latest: null, pinned: null, chosen: { gripper: false, policy: false },
        past: { [DEPTH]: new Map(), [VERIFY]: new Map() }, now: {} };
  cells.set(name, c);
  drawDiagram(c);
  fillControls(c);
  const main = document.getElementById("cells");
  document.getElementById("empty").hidden = true;
  const after = [...cells.keys()].sort().find(n => n > name);
  main.insertBefore(node, after ? cells.get(after).node : null);
  el(node, ".show-map").addEventListener("change", () => showQuality(c));
  el(node, ".zoom").addEventListener("change", () => zoom(c));
  el(node, ".scrub").addEventListener("input", () => scrub(c, Number(el(node, ".scrub").value)));
  el(node, "button.live").addEventListener("click", () => goLive(c));
  return c;
}

function drawDiagram(c) {
  const d = el(c.node, ".diagram");
  const defs = svg("defs", {}, d);
  const m = svg("marker", { id: "arrow", viewBox: "0 0 8 8", refX: 7, refY: 4, markerWidth: 6, markerHeight: 6,
                            orient: "auto-start-reverse" }, defs);
  svg("path", { d: "M0,0 L8,4 L0,8 z", fill: "#9ca3af" }, m);
  c.edges = new Map();
  const pairs = new Set(machine.transitions.map(([s, t]) => s + ">" + t));
  for (const [s, t, ev] of machine.transitions) {
    const key = s + ">" + t;
    if (c.edges.has(key) || !LAYOUT[s] || !LAYOUT[t]) continue;
    const [x1, y1, x2, y2] = clip(LAYOUT[s], LAYOUT[t], pairs.has(t + ">" + s) ? 5 : 0);
    const minor = t === "fault" || t === "done" || (s === "fault" && t === "reset");
    const line = svg("line", { x1, y1, x2, y2, class: "edge" + (minor ? " minor" : "") }, d);
    svg("title", {}, line).textContent = `${s} → ${t}: ${ev}`;
    c.edges.set(key, line);
  }
  c.nodes = new Map();
  for (const s of machine.states) {
    const at = LAYOUT[s];
    if (!at) continue;
    const g = svg("g", { class: "node" + (machine.safe_points.includes(s) ? " safe" : ""), "data-state": s }, d);
    svg("rect", { x: at[0] - BOX[0] / 2, y: at[1] - BOX[1] / 2, width: BOX[0], height: BOX[1] }, g);
    svg("text", { x: at[0], y: at[1] }, g).textContent = s;
    c.nodes.set(s, g);
  }
}

// the segment between two boxes' borders, shifted sideways by `off` (two-way pairs stay apart)
function clip(a, b, off) {
  const dx = b[0] - a[0], dy = b[1] - a[1], len = Math.hypot(dx, dy) || 1;
  const nx = -dy / len * off, ny = dx / len * off;
  const t = Math.min(BOX[0] / 2 / Math.abs(dx || 1e-9), BOX[1] / 2 / Math.abs(dy || 1e-9)) + 0.02;
  return [a[0] + dx * t + nx, a[1] + dy * t + ny, b[0] - dx * t + nx, b[1] - dy * t + ny];
}

function fillControls(c) {
  const g = el(c.node, "select.gripper"), p = el(c.node, "select.policy");
  for (const name of options.grippers) g.add(new Option(name, name));
  for (const name of options.policies) p.add(new Option(name, name));
  // the drop-downs follow what the cell has mounted until the user picks something else
  g.addEventListener("change", () => { c.chosen.gripper = true; });
  p.addEventListener("change", () => { c.chosen.policy = true; });
  for (const b of c.node.querySelectorAll("button[data-command]")) {
    b.addEventListener("click", () => send(c, b.dataset.command));
  }
}

async function send(c, command) {
  const args = {};
  if (command === "gripper") args.name = el(c.node, "select.gripper").value;
  if (command === "policy") {
    args.name = el(c.node, "select.policy").value;
    const model = el(c.node, "input.model").value.trim();
    if (model) args.model = model;
  }
  const out = el(c.node, ".reply");
  out.className = "reply";
  out.textContent = `${command}…`;
  try {
    const r = await fetch(`/api/cells/${encodeURIComponent(c.name)}/cmd`, {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ command, args }) });
    const reply = await r.json();
    out.className = "reply " + (reply.ok ? "ok" : "bad");
    out.textContent = reply.ok
      ? `${command}: ok` + (reply.applies ? `, applies ${reply.applies}` : "") + (reply.state ? ` (state ${reply.state})` : "")
      : `${command}: ${reply.error}`;
  } catch (e) {
    out.className = "reply bad";
    out.textContent = `${command}: the dashboard server did not answer (${e})`;
  }
}

// ---------------------------------------------------------------- what comes in
function onState(c, m) {
  el(c.node, ".state-name").textContent = m.state;
  // during a push `attempt` is null and `push` numbers it: pushes are counted apart from attempts
  const doing = m.state === "push" && m.push != null ? `push ${m.push}` : `attempt ${m.attempt ?? "—"}`;
  el(c.node, ".where").textContent = `trial ${m.trial ?? "—"} · ${doing} · ${m.gripper} · ${m.policy}`;
  follow(el(c.node, "select.gripper"), m.gripper, c.chosen.gripper);
  follow(el(c.node, "select.policy"), m.policy, c.chosen.policy);
  for (const [s, g] of c.nodes) g.classList.toggle("lit", s === m.state);
  if (m.prev && m.prev !== m.state) {
    const edge = c.edges.get(m.prev + ">" + m.state);
    if (edge) {
      for (const e of c.edges.values()) e.classList.remove("taken");
      edge.classList.add("taken");
    }
  }
  const line = m.prev ? `${m.prev} → ${m.state}  (${m.event})` : `${m.state}  (${m.event})`;
  const pending = Object.keys(m.pending || {});
  c.transitions.unshift(line + (pending.length ? `  pending: ${pending.join(", ")}` : ""));
  c.transitions.length = Math.min(c.transitions.length, 4);
  el(c.node, ".transitions").replaceChildren(...c.transitions.map(t => Object.assign(document.createElement("li"), { textContent: t })));
  timed("state", m);
}

function follow(select, value, chosen) {
  if (chosen || typeof value !== "string") return;
  if (![...select.options].some(o => o.value === value)) select.add(new Option(value, value));
  select.value = value;
}

function onSummary(c, m) {
  const q = (cls, text) => { el(c.node, cls).textContent = text; };
  q(".s-attempts", `${m.attempts} (${m.successes} ok)`);
  const ci = m.success_rate_ci95;
  q(".s-rate", `${fmt(100 * m.success_rate, 0)}%` + (ci ? ` [${fmt(100 * ci[0], 0)}, ${fmt(100 * ci[1], 0)}]` : ""));
  q(".s-tc", m.mean_t_c_s == null ? "—" : `${fmt(1000 * m.mean_t_c_s, 1)} ms`);
  q(".s-te", m.mean_t_e_s == null ? "—" : `${fmt(m.mean_t_e_s, 2)} s`);
  q(".s-mpph", fmt(m.mpph, 0));
  q(".s-left", m.objects_left ?? "—");
  q(".s-trial", m.trial);
  q(".s-end", m.done ? m.reason : "running");
  q(".s-of-trial", `(trial ${m.trial})`);
  // the trial's pushes (a cell from before pushes sends none), with the outcomes of those this page saw
  const seen = pushOutcomes(c.attempts.filter(a => a.kind === "push" && a.trial === m.trial));
  q(".s-pushes", m.pushes == null ? "—" : `${m.pushes}` + (seen ? ` (${seen})` : ""));
  if (m.done) c.trialEnds.set(m.trial, m.reason);   // keyed by trial: the replay may repeat one
  seenCount(c);
}

// "moved 2, no_move 1": the outcomes of some pushes, most frequent first
function pushOutcomes(pushes) {
  const n = new Map();
  for (const p of pushes) n.set(p.outcome, (n.get(p.outcome) || 0) + 1);
  return [...n].sort((a, b) => b[1] - a[1]).map(([o, k]) => `${o} ${k}`).join(", ");
}

// the figures over all the trials seen: grasp attempts, pushes apart, and how the trials ended
function seenCount(c) {
  const grasps = c.attempts.filter(a => a.kind !== "push"), pushes = c.attempts.filter(a => a.kind === "push");
  const ok = grasps.filter(a => a.success).length;
  let text = grasps.length || !pushes.length
    ? `${grasps.length} attempts, ${ok} ok` + (grasps.length ? ` (${fmt(100 * ok / grasps.length, 0)}%)` : "")
    : "no attempt yet";
  if (pushes.length) text += ` · ${pushes.length} push${pushes.length > 1 ? "es" : ""} (${pushOutcomes(pushes)})`;
  if (c.trialEnds.size) {
    const clear = [...c.trialEnds.values()].filter(r => r === "bin_clear").length;
    text += ` · ${c.trialEnds.size} trial${c.trialEnds.size > 1 ? "s" : ""} ended, ${clear} bin_clear`;
  }
  el(c.node, ".seen-count").textContent = text;
}

function onAttempt(c, m) {
  // a record with no kind is a grasp's (a cell from before pushes); a push's `attempt` is its push number
  const kind = m.kind === "push" ? "push" : "grasp";
  c.attempts.push({ success: !!m.success, outcome: m.outcome, attempt: m.attempt, trial: m.trial,
                    kind, grasp: m.grasp || null, push: kind === "push" ? m.push || null : null });
  if (c.attempts.length > KEPT) c.attempts.shift();
  const strip = el(c.node, ".strip");
  const s = document.createElement("span");
  s.className = (kind === "push" ? "push " : "") + "o-" + m.outcome;
  s.title = `${kind === "push" ? "push" : "attempt"} ${m.attempt}: ${m.outcome}`;
  strip.appendChild(s);
  while (strip.children.length > 40) strip.firstChild.remove();
  seenCount(c);
  plot(c);
  timeline(c);
}

// ---------------------------------------------------------------- the timeline: scrub back
// pushes have numbers of their own, so a push's key says so: push 1 is not attempt 1
function frameKey(trial, attempt, kind) { return kind === "push" ? `${trial}:push${attempt}` : `${trial}:${attempt}`; }

function timeline(c) {
  const r = el(c.node, ".scrub"), n = c.attempts.length;
  r.disabled = n === 0;
  r.max = Math.max(0, n - 1);
  if (c.pinned === null) r.value = r.max;
  else {   // the attempt looked at stays under the thumb as older ones fall off the front
    const i = c.attempts.findIndex(a => frameKey(a.trial, a.attempt, a.kind) === c.pinned);
    if (i < 0) goLive(c); else r.value = i;
  }
}

function scrub(c, i) {
  const a = c.attempts[i];
  if (!a) return;
  if (i === c.attempts.length - 1 && c.pinned === null) return;
  c.pinned = frameKey(a.trial, a.attempt, a.kind);
  el(c.node, "button.live").disabled = false;
  c.node.classList.add("scrubbing");
  const f = c.frames.get(c.pinned);
  const where = a.kind === "push"
    ? `trial ${a.trial} · push ${a.attempt}: ${a.outcome}` + (a.push && a.push.reason ? ` (${a.push.reason})` : "")
    : `trial ${a.trial} · attempt ${a.attempt}: ${a.outcome}` +
      (a.grasp && typeof a.grasp.score === "number" ? `, score ${fmt(a.grasp.score, 2)}` : "");
  el(c.node, ".scrub-info").textContent = f ? where : `${where} (no frame kept for it: frames come at most [bus] frame_rate_hz)`;
  el(c.node, ".scrub-info").className = "scrub-info o-text-" + a.outcome;
  if (f) showFrame(c, f);
  else { el(c.node, "svg.grasp").replaceChildren(); el(c.node, "img.overlay").hidden = true; }
  // that attempt's depth and verify views where they were kept, else the latest (their captions say which)
  for (const [schema, show] of [[DEPTH, showDepth], [VERIFY, showVerify]]) {
    const m = c.past[schema].get(c.pinned) || c.now[schema];
    if (m) show(c, m);
  }
}

function goLive(c) {
  c.pinned = null;
  c.node.classList.remove("scrubbing");
  el(c.node, "button.live").disabled = true;
  el(c.node, ".scrub-info").textContent = "live";
  el(c.node, ".scrub-info").className = "scrub-info";
  const r = el(c.node, ".scrub");
  r.value = r.max;
  if (c.latest) showFrame(c, c.latest);
  if (c.now[DEPTH]) showDepth(c, c.now[DEPTH]);
  if (c.now[VERIFY]) showVerify(c, c.now[VERIFY]);
}

// a picture kept by the attempt it belongs to, for the timeline; shown now unless the user looks back
function keep(c, schema, m, show) {
  if (m.attempt != null) {   // a grasp's (a depth or verify view has no push number to key a push by)
    const past = c.past[schema];
    past.set(frameKey(m.trial, m.attempt), m);
    while (past.size > KEPT_FRAMES) past.delete(past.keys().next().value);
  }
  c.now[schema] = m;
  if (c.pinned === null) show(c, m);
}

// the success rate over the grasp attempts seen (a push is no pick to count against it), with its
// axes: rate 0-100% up, attempts seen across
function plot(c) {
  const p = el(c.node, ".plot");
  const grasps = c.attempts.filter(a => a.kind !== "push");
  const n = grasps.length, L = 36, R = 334, T = 6, B = 96;
  const x = i => (n <= 1 ? R : L + (i / (n - 1)) * (R - L)), y = r => B - r * (B - T);
  let ok = 0;
  const cum = [], roll = [];
  grasps.forEach((a, i) => {
    ok += a.success;
    cum.push(`${x(i).toFixed(1)},${y(ok / (i + 1)).toFixed(1)}`);
    const w = grasps.slice(Math.max(0, i - 19), i + 1);
    roll.push(`${x(i).toFixed(1)},${y(w.filter(v => v.success).length / w.length).toFixed(1)}`);
  });
  p.replaceChildren();
  for (const r of [0, 0.5, 1]) {
    svg("line", { x1: L, x2: R, y1: y(r), y2: y(r), class: "grid" }, p);
    svg("text", { x: L - 4, y: y(r), class: "axis y" }, p).textContent = `${100 * r}%`;
  }
  svg("line", { x1: L, x2: L, y1: T, y2: B, class: "frame-line" }, p);
  if (n) {
    const first = grasps[0], last = grasps[n - 1];
    svg("text", { x: L, y: B + 12, class: "axis x start" }, p).textContent = `${first.trial}:${first.attempt}`;
    svg("text", { x: R, y: B + 12, class: "axis x end" }, p).textContent = `${last.trial}:${last.attempt}`;
  }
  svg("text", { x: (L + R) / 2, y: B + 12, class: "axis x title" }, p).textContent =
    `attempts seen (trial:attempt), ${n}`;
  svg("polyline", { points: roll.join(" "), class: "roll" }, p);
  svg("polyline", { points: cum.join(" "), class: "cum" }, p);
}

function onFrame(c, m) {
  const key = m.attempt != null && m.grasp ? frameKey(m.trial, m.attempt)
    : m.push_number != null && m.push ? frameKey(m.trial, m.push_number, "push") : null;
  if (key) {
    c.frames.set(key, m);
    while (c.frames.size > KEPT_FRAMES) c.frames.delete(c.frames.keys().next().value);
  }
  c.latest = m;
  if (c.pinned === null) showFrame(c, m);
  timed("frame", m);
}

function showFrame(c, m) {
  c.frame = m;
  const img = el(c.node, "img.frame");
  img.src = m.src;
  img.hidden = false;
  el(c.node, ".no-frame").hidden = true;
  const g = el(c.node, "svg.grasp");
  g.replaceChildren();
  if (!m.width || !m.height) { c.frame = null; return; }   // a frame without its description: shown bare
  g.setAttribute("viewBox", `0 0 ${m.width} ${m.height}`);
  const s = m.scale || 1;
  if (m.bin_region) {
    const [u0, v0, u1, v1] = m.bin_region;
    svg("rect", { x: u0 * s, y: v0 * s, width: (u1 - u0) * s, height: (v1 - v0) * s, fill: "none",
                  stroke: "#fff", "stroke-dasharray": "6 4", "stroke-opacity": 0.7 }, g);
  }
  if (m.grasp) drawGrasp(g, m.grasp, s, m.width);
  if (m.push) drawPush(g, m.push, s, m.width);
  zoom(c);
  el(c.node, ".frame-info").textContent =
    m.grasp ? `attempt ${m.attempt}: planned, score ${fmt(m.grasp.score, 2)}`
    : m.push ? `push ${m.push_number ?? "—"}: planned (${m.push.reason || "no reason given"}), ${fmt(100 * m.push.length_m, 0)} cm`
    : `frame ${m.frame_id}: ${m.event}, no grasp`;
  showQuality(c);
}

// the chosen grasp: its centre, the closing line across the open fingers' span, a jaw at each end
function drawGrasp(g, grasp, s, width) {
  const u = grasp.u_px * s, v = grasp.v_px * s, a = grasp.angle_rad;
  // the open fingers' span when the cell knows it, else a tenth of the frame
  const half = (grasp.opening_px ? grasp.opening_px * s : width / 10) / 2, jaw = Math.max(4, half * 0.3);
  const ca = Math.cos(a), sa = Math.sin(a), w = Math.max(2, width / 220);
  const ends = [[u - ca * half, v - sa * half], [u + ca * half, v + sa * half]];
  svg("line", { x1: ends[0][0], y1: ends[0][1], x2: ends[1][0], y2: ends[1][1], stroke: "#ff2d55", "stroke-width": w }, g);
  for (const [ex, ey] of ends) {
    svg("line", { x1: ex + sa * jaw, y1: ey - ca * jaw, x2: ex - sa * jaw, y2: ey + ca * jaw,
                  stroke: "#ff2d55", "stroke-width": 2 * w, "stroke-linecap": "round" }, g);
  }
  svg("circle", { cx: u, cy: v, r: 2 * w, fill: "#ff2d55", stroke: "#fff", "stroke-width": w / 2 }, g);
}

// the planned push: an arrow from where the closed fingers go down, along the direction they travel,
// as long as the push (captured pixels, scaled like the grasp), and its reason beside the start
function drawPush(g, push, s, width) {
  const u = push.u_px * s, v = push.v_px * s, a = push.angle_rad, w = Math.max(2, width / 220);
  const len = (typeof push.length_px === "number" && push.length_px > 0 ? push.length_px * s : width / 8);
  const ca = Math.cos(a), sa = Math.sin(a), head = Math.max(6, Math.min(len * 0.3, 5 * w));
  const x2 = u + ca * len, y2 = v + sa * len, colour = "#00b4ff";
  const arrow = svg("g", { class: "push-arrow" }, g);
  svg("line", { x1: u, y1: v, x2: x2 - ca * head * 0.8, y2: y2 - sa * head * 0.8, stroke: colour,
                "stroke-width": w, "stroke-linecap": "round" }, arrow);
  const bx = x2 - ca * head, by = y2 - sa * head, hw = head * 0.55;
  svg("polygon", { points: `${x2},${y2} ${bx - sa * hw},${by + ca * hw} ${bx + sa * hw},${by - ca * hw}`,
                   fill: colour }, arrow);
  svg("circle", { cx: u, cy: v, r: 2 * w, fill: colour, stroke: "#fff", "stroke-width": w / 2 }, arrow);
  if (push.reason) {
    // the label on the side away from the arrow, so that it never covers the path
    const lx = u - ca * 4 * w, ly = v - sa * 4 * w;
    const t = svg("text", { x: lx, y: ly, class: "push-label", "font-size": Math.max(9, width / 60),
                            "text-anchor": ca > 0.3 ? "end" : ca < -0.3 ? "start" : "middle",
                            "dominant-baseline": sa > 0.3 ? "auto" : sa < -0.3 ? "hanging" : "central" }, arrow);
    t.textContent = push.reason;
  }
}

// "bin only": the view shows the bin and a margin around it, the frame (and all drawn over it) moved
// and scaled as one stage behind that window
function zoom(c) {
  const view = el(c.node, ".view"), stage = el(c.node, ".stage"), f = c.frame;
  const on = el(c.node, ".zoom").checked && f && f.bin_region;
  view.classList.toggle("zoomed", !!on);
  if (!on) { view.style.aspectRatio = ""; stage.style.cssText = ""; return; }
  const s = f.scale || 1, [u0, v0, u1, v1] = f.bin_region.map(x => x * s);
  const pad = 0.06 * Math.max(u1 - u0, v1 - v0);
  const x0 = Math.max(0, u0 - pad), y0 = Math.max(0, v0 - pad);
  const w = Math.min(f.width, u1 + pad) - x0, h = Math.min(f.height, v1 + pad) - y0;
  view.style.aspectRatio = `${w} / ${h}`;
  stage.style.width = `${(100 * f.width) / w}%`;
  stage.style.left = `${(-100 * x0) / w}%`;
  stage.style.top = `${(-100 * y0) / h}%`;
}

function onQuality(c, m) { c.quality = m; showQuality(c); }

function showQuality(c) {
  const img = el(c.node, "img.overlay"), q = c.quality, f = c.frame;
  const matches = q && (!f || q.frame_seq == null || q.frame_seq === f.seq);
  if (matches && img.getAttribute("src") !== q.src) img.src = q.src;
  img.hidden = !(matches && el(c.node, ".show-map").checked);
}

function onDepth(c, m) { keep(c, DEPTH, m, showDepth); }

function showDepth(c, m) {
  el(c.node, ".depth-img").src = m.src;
  el(c.node, ".depth-info").textContent = `depth, attempt ${m.attempt ?? "—"}: near (bright) ${fmt(m.near_m, 3)} m` +
    ` … far (dark) ${fmt(m.far_m, 3)} m`;
}

function onVerify(c, m) { keep(c, VERIFY, m, showVerify); }

function showVerify(c, m) {
  el(c.node, ".verify-img").src = m.src;
  el(c.node, ".verify-info").textContent =
    `verify, attempt ${m.attempt}: before the grasp | after the lift → ${m.success ? "held" : "empty"}`;
}

function onPresence(c, m) {
  const a = el(c.node, ".alive");
  a.textContent = m.alive ? "alive" : "gone";
  a.className = "alive " + (m.alive ? "yes" : "no");
  c.node.classList.toggle("gone", !m.alive);
}

function setBus(m) {
  const b = document.getElementById("bus");
  b.className = "bus " + m.bus;
  b.textContent = m.bus === "connected" ? `bus: ${m.connect.join(", ")}`
    : m.bus === "waiting" ? `waiting for the bus: ${m.error}` : m.bus;
}

const HANDLERS = { [STATE]: onState, [SUMMARY]: onSummary, [ATTEMPT]: onAttempt, [FRAME]: onFrame,
                   [QUALITY]: onQuality, [DEPTH]: onDepth, [VERIFY]: onVerify, [PRESENCE]: onPresence };

function handle(m) {
  if (m.schema === DASHBOARD) return setBus(m);
  const h = HANDLERS[m.schema];
  if (h && typeof m.cell === "string") h(card(m.cell), m);
}

function connect() {
  const es = new EventSource("/api/events");
  // each (re)connection starts with the server's replay of every cell: start the cards afresh
  es.onopen = () => { for (const c of cells.values()) c.node.remove(); cells.clear(); };
  es.onmessage = e => handle(JSON.parse(e.data));
  es.onerror = () => {
    const b = document.getElementById("bus");
    b.className = "bus lost";
    b.textContent = "dashboard server lost; retrying…";
  };
}

async function start() {
  [machine, options] = await Promise.all(["/api/machine", "/api/options"].map(u => fetch(u).then(r => r.json())));
  connect();
}
start();
