// rig-daq dashboard: the rig panel, the live plot with the model's estimate, start/abort, runs.
// Plain JavaScript, no build step. Every data call sends the token in the Authorization header;
// the live stream is a fetch stream for the same reason (EventSource cannot send a header).
"use strict";

const TOKEN_KEY = "rig-daq-token";
const HISTORY_POINTS = 3000;    // a late joiner's first view of the run: rows a series
const MAX_ROWS = 8000;          // beyond this the plot keeps every other row: memory and frame time stay flat
const SERIES = ["shoe_c", "beam_c", "rim_c", "tyre_avg_c", "tyre_max_c", "braking_power_w"];
const READINGS = ["speed_kmh", "axle_force_n", "driving_power_w", "braking_power_w", "shoe_c", "beam_c",
  "tyre_avg_c", "tyre_max_c", "rim_c"];
const MARKED = new Set(["fault", "limit", "operator", "gap", "drill"]);

const $ = (selector) => document.querySelector(selector);
const stats = window.rigStats = { firstDraw: null, frames: 0, frameMs: [], rows: 0, maxRows: MAX_ROWS,   // bench/dashboard.py
  resizeListeners: 0 };   // window listeners the plots hold (one per plot on the page, tests)
const resizers = new Map();   // plot container → its window resize listener: a new plot there replaces the old one's
let token = sessionStorage.getItem(TOKEN_KEY);
let protocol = null;
// a column's unit from the run folder's schema (GET /protocol: units), e.g. unit("shoe_c") → "°C"
const unit = (column) => (protocol && protocol.units && protocol.units[column]) || "";
// and its name on plots and pages (GET /protocol: labels), e.g. label("tyre_avg_c") → "tyre avg (L1)"
const label = (column) => (protocol && protocol.labels && protocol.labels[column]) || column;

class AuthError extends Error {}

// -- the server -------------------------------------------------------------------------------
async function api(path, options = {}) {
  const headers = { ...(options.headers || {}), Authorization: `Bearer ${token}` };
  let response = await fetch(path, { ...options, headers });
  // the service's heavy reads are a few at once (429, Retry-After of seconds): asked again, a few times;
  // a sign-in lockout's minute is not waited out here
  for (let tries = 0; tries < 5 && response.status === 429; tries++) {
    const wait = Number(response.headers.get("retry-after")) || 1;
    if (wait > 5) break;
    await new Promise((done) => setTimeout(done, wait * 1000));
    response = await fetch(path, { ...options, headers });
  }
  if (response.status === 401) {
    showLogin("The token was refused: it is wrong, or the service now has another one. Paste the current token.");
    throw new AuthError("401");
  }
  return response;
}

async function apiJson(path, options) {
  const response = await api(path, options);
  const body = await response.json();
  if (!response.ok) throw new Error(body.detail || response.statusText);
  return body;
}

// Server-sent events read from a fetch stream: "event: kind" / "data: json" blocks split on a blank line.
async function readStream(path, onEvent, signal) {
  const response = await api(path, { signal });
  if (!response.ok) throw new Error(`stream: ${response.status}`);
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    const blocks = (buffer + value).split("\n\n");
    buffer = blocks.pop();
    for (const block of blocks) {
      let kind = "message", data = "";
      for (const line of block.split("\n")) {
        if (line.startsWith("event: ")) kind = line.slice(7);
        else if (line.startsWith("data: ")) data += line.slice(6);
      }
      if (data) onEvent(kind, JSON.parse(data));
    }
  }
}

// -- formatting -------------------------------------------------------------------------------
const fmt = (v, digits = 1) => (v === null || v === undefined || Number.isNaN(v) ? "—" : Number(v).toFixed(digits));
const hours = (s) => `${(s / 3600).toFixed(2)} h`;
// h:mm, as a technician reads a test's time (−0:12 before brake-on on a compare plot)
function hmm(s) {
  const m = Math.round(Math.abs(s) / 60);
  return `${s < 0 && m ? "−" : ""}${Math.floor(m / 60)}:${String(m % 60).padStart(2, "0")}`;
}
// ticks on round minutes, whole hours (GET /protocol: time_steps_s, rig_daq.timeaxis's); beyond 2 h a tick
// on every whole hour (or every 2nd, 4th); shorter runs on round minutes
const timeSteps = (u, axis, min, max) => {
  const steps = protocol.time_steps_s;
  return max - min > 7200 ? steps.filter((s) => s >= 3600) : steps;
};
const timeAxis = (label) => ({ label, incrs: timeSteps, space: 60, values: (u, v) => {
  const labels = v.map(hmm);
  if (u.root.parentElement) u.root.parentElement.dataset.ticks = labels.join(" ");   // what the axis shows (tests)
  return labels;
} });
function clock(s) {
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = Math.floor(s % 60);
  return `${h}:${String(m).padStart(2, "0")}:${String(sec).padStart(2, "0")}`;
}
function estimateWords(p) {
  if (!p) return "";
  const what = p.limit === null ? "no limit before the end of braking"
    : `the ${p.limit} limit (${p.limit_c} °C) in about ${hours(p.limit_in_s)} of test time`;
  return `Model estimate (not a safety function): ${what}.`;
}
function element(tag, text, className) {
  const e = document.createElement(tag);
  if (text !== undefined) e.textContent = text;
  if (className) e.className = className;
  return e;
}

// -- the plot ---------------------------------------------------------------------------------
// One row a second (the PLC's samples), with the latest thermocouple and camera values then.
class Trace {
  constructor() { this.t = []; this.cols = SERIES.map(() => []); this.held = {}; }

  load(series) {
    this.t = series.t_s.slice();
    this.cols = SERIES.map((name) => series[name].slice());
    SERIES.forEach((name, i) => { this.held[name] = this.cols[i][this.cols[i].length - 1] ?? null; });
  }

  hold(data) { for (const name of SERIES) if (name in data) this.held[name] = data[name]; }

  push(t, plc) {
    if (this.t.length && t <= this.t[this.t.length - 1]) return;
    this.t.push(t);
    SERIES.forEach((name, i) => this.cols[i].push(name === "braking_power_w" ? plc.braking_power_w : this.held[name] ?? null));
    if (this.t.length > MAX_ROWS) this.thin();
  }

  thin() {   // every other row, the newest kept
    const keep = (a) => a.filter((_, i) => i % 2 === (a.length - 1) % 2);
    this.t = keep(this.t);
    this.cols = this.cols.map(keep);
  }
}

// one window resize listener per plot container: a new plot there replaces the old one's
function resizeWith(container, plot) {
  const resize = () => plot.setSize({ width: Math.max(container.clientWidth - 2, 400), height: plot.height });
  if (resizers.has(container)) window.removeEventListener("resize", resizers.get(container));
  resizers.set(container, resize);
  window.addEventListener("resize", resize);
  stats.resizeListeners = resizers.size;
}

class Chart {
  constructor(container, limits) {
    this.trace = new Trace();
    this.limits = limits;            // {brake_c, tyre_c}
    this.marks = [];                 // {t_s, label, fault}
    this.prediction = null;
    this.pending = false;
    this.started = null;
    this.container = container;
    container.replaceChildren();
    const brake = "#d1495b", tyre = "#30638e";
    this.plot = new uPlot({
      width: Math.max(container.clientWidth - 2, 400), height: 420,
      scales: { x: { time: false }, C: { range: (u, lo, hi) => this.range(lo, hi) }, W: { auto: true } },
      axes: [
        timeAxis("test time (h:mm)"),
        { scale: "C", label: unit("shoe_c") },
        { scale: "W", side: 1, label: `braking power (${unit("braking_power_w")})`, grid: { show: false } },
      ],
      series: [
        { label: "test time", value: (u, v) => (v === null ? "—" : clock(v)) },
        { label: label("shoe_c"), scale: "C", stroke: brake, width: 2 },
        { label: label("beam_c"), scale: "C", stroke: "#edae49" },
        { label: label("rim_c"), scale: "C", stroke: "#00798c" },
        { label: label("tyre_avg_c"), scale: "C", stroke: tyre, width: 2 },
        { label: label("tyre_max_c"), scale: "C", stroke: "#7a9cc6" },
        { label: label("braking_power_w"), scale: "W", stroke: "#8c8c8c", width: 1 },
        { label: `${label("shoe_c")} (model)`, scale: "C", stroke: brake, dash: [6, 4] },
        { label: `${label("tyre_avg_c")} (model)`, scale: "C", stroke: tyre, dash: [6, 4] },
      ],
      hooks: { draw: [(u) => this.overlay(u)] },
    }, this.data(), container);
    resizeWith(container, this.plot);
  }

  range(lo, hi) {
    const top = Math.max(hi ?? 0, this.limits.brake_c ?? 0, this.limits.tyre_c ?? 0);
    return [Math.min(lo ?? 0, 0), Math.ceil(top * 1.08 / 10) * 10];
  }

  // measured rows, then the model's curve beyond the last of them
  data() {
    const tr = this.trace, n = tr.t.length, none = new Array(n).fill(null);
    const x = tr.t.slice(), cols = tr.cols.map((c) => c.slice()), shoe = none.slice(), tyre = none.slice();
    const p = this.prediction, last = n ? tr.t[n - 1] : -Infinity;
    if (p && p.curve) {
      p.curve.t_from_now_s.forEach((dt, i) => {
        const t = p.t_s + dt;
        if (t <= last) return;
        x.push(t);
        cols.forEach((c) => c.push(null));
        shoe.push(p.curve.shoe_c[i]);
        tyre.push(p.curve.tyre_c[i]);
      });
    }
    return [x, ...cols, shoe, tyre];
  }

  schedule() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.started = performance.now();
      this.plot.setData(this.data());
    });
  }

  overlay(u) {   // limit lines, phase changes and faults, drawn over the series
    const { ctx, bbox } = u, dpr = devicePixelRatio || 1;
    ctx.save();
    ctx.font = `${11 * dpr}px sans-serif`;
    for (const [value, name, color] of [[this.limits.brake_c, "brake limit", "#d1495b"], [this.limits.tyre_c, "tyre limit", "#30638e"]]) {
      if (value == null) continue;
      const y = u.valToPos(value, "C", true);
      ctx.strokeStyle = ctx.fillStyle = color;
      ctx.setLineDash([2 * dpr, 3 * dpr]);
      ctx.beginPath(); ctx.moveTo(bbox.left, y); ctx.lineTo(bbox.left + bbox.width, y); ctx.stroke();
      ctx.fillText(`${name} ${value} ${unit("shoe_c")}`, bbox.left + 4 * dpr, y - 3 * dpr);
    }
    ctx.setLineDash([]);
    let labelledTo = -Infinity;   // a label only where it does not run into the one before
    for (const mark of this.marks) {
      const x = u.valToPos(mark.t_s, "x", true);
      if (!(x >= bbox.left && x <= bbox.left + bbox.width)) continue;
      ctx.strokeStyle = ctx.fillStyle = mark.fault ? "#b42318" : "#6e7781";
      ctx.beginPath(); ctx.moveTo(x, bbox.top); ctx.lineTo(x, bbox.top + bbox.height); ctx.stroke();
      if (x > labelledTo) {
        ctx.fillText(mark.label, x + 3 * dpr, bbox.top + (mark.fault ? 26 : 12) * dpr);
        labelledTo = x + ctx.measureText(mark.label).width + 6 * dpr;
      }
    }
    ctx.restore();
    if (this.trace.t.length && stats.firstDraw === null) stats.firstDraw = performance.now();
    if (this.started !== null) {
      stats.frames += 1;
      stats.frameMs.push(performance.now() - this.started);
      if (stats.frameMs.length > 600) stats.frameMs.splice(0, 300);
      this.started = null;
    }
    stats.rows = this.trace.t.length;
    this.container.dataset.rows = String(this.trace.t.length);   // each plot's own count (tests)
  }
}

const EVENTS_SHOWN = 500;   // the newest; the run's events.csv has them all

function addEvent(list, e) {
  const item = element("li", `${clock(e.t_s)}  ${e.kind}: ${e.message}`, e.kind);
  list.prepend(item);
  while (list.children.length > EVENTS_SHOWN) list.lastChild.remove();
}

// a run's phases and other events as one list in time order (phases first at a tie: they open what follows)
function addEvents(list, phases, events) {
  phases.map((p) => ({ t_s: p.t_s, kind: "phase", message: p.phase, order: 0 }))
    .concat(events.map((e) => ({ ...e, order: 1 })))
    .sort((a, b) => a.t_s - b.t_s || a.order - b.order)
    .forEach((e) => addEvent(list, e));
}

// -- live view --------------------------------------------------------------------------------
const live = { runId: null, chart: null, controller: null, rig: null };

async function follow(runId) {
  if (live.controller) live.controller.abort();
  live.runId = runId;
  live.controller = new AbortController();
  const events = $("#events");
  events.replaceChildren();
  $("#outcome").textContent = "";
  let chart = null;
  const ensure = (meta) => { chart = chart || (live.chart = new Chart($("#plot"), meta.limits || (live.rig && live.rig.limits) || {})); return chart; };
  const onEvent = (kind, d) => {
    if (kind === "run") { ensure(d); return; }
    const c = ensure({});
    if (kind === "history") {
      c.trace.load(d.series);
      c.marks = d.phases.map((p) => ({ t_s: p.t_s, label: p.phase }))
        .concat(d.events.filter((e) => MARKED.has(e.kind)).map((e) => ({ t_s: e.t_s, label: e.kind, fault: true })));
      addEvents(events, d.phases, d.events);
      c.prediction = d.prediction;
    } else if (kind === "thermocouples" || kind === "thermal") {
      c.trace.hold(d);
      return;
    } else if (kind === "plc") {
      c.trace.push(d.t_s, d);
    } else if (kind === "phase") {
      c.marks.push({ t_s: d.t_s, label: d.phase });
      addEvent(events, { t_s: d.t_s, kind: "phase", message: d.phase });
    } else if (kind === "event") {
      if (MARKED.has(d.kind)) c.marks.push({ t_s: d.t_s, label: d.kind, fault: true });
      addEvent(events, d);
    } else if (kind === "prediction") {
      c.prediction = d;
      $("#prediction").textContent = estimateWords(d);
    } else if (kind === "end") {
      const reason = d.abort_reason ? `: ${d.abort_reason}` : "";
      $("#outcome").textContent = `Run ${d.id} ${d.outcome}${reason}`;
      $("#outcome").className = `outcome-${d.outcome}`;
    }
    c.schedule();
  };
  try {
    await readStream(`/runs/${encodeURIComponent(runId)}/stream?points=${HISTORY_POINTS}`, onEvent, live.controller.signal);
  } catch (err) {
    if (err.name !== "AbortError" && !(err instanceof AuthError)) $("#connection").textContent = `stream broke: ${err.message}`;
  }
}

function showRig(rig) {
  live.rig = rig;
  $("#plc-link").textContent = rig.plc_link === null ? "—" : rig.plc_link ? "connected" : "LOST";
  $("#clock").textContent = rig.clock.simulated ? `simulated ×${rig.clock.speed}` : "real time";
  $("#phase").textContent = rig.phase;
  $("#run-id").textContent = rig.run_id || "—";
  const over = { shoe_c: rig.limits.brake_c, tyre_avg_c: rig.limits.tyre_c };
  const cells = READINGS.map((key) => {
    const r = rig.readings[key];
    const box = element("div", undefined, r && over[key] !== undefined && r.value >= over[key] ? "over" : "");
    box.append(element("dt", label(key)), element("dd", r ? `${fmt(r.value, key.endsWith("_c") ? 1 : 0)} ${r.unit}` : "—"));
    return box;
  });
  const limits = element("div");
  limits.append(element("dt", "Limits in force"),
    element("dd", `brake ${rig.limits.brake_c} ${unit("shoe_c")} · tyre ${rig.limits.tyre_c} ${unit("tyre_avg_c")}`));
  $("#readings").replaceChildren(...cells, limits);
  showProgress(rig);
  $("#prediction").textContent = rig.state === "running" ? estimateWords(rig.prediction) : "";
  $("#abort").disabled = rig.state !== "running";
}

function showProgress(rig) {
  const bar = $("#phase-bar");
  if (rig.state !== "running" || !rig.durations_h) {
    bar.replaceChildren();
    $("#progress-text").textContent = rig.state === "running" ? "" : "No test is running.";
    return;
  }
  const setUp = rig.set_up_s, free = rig.durations_h.free_roll * 3600, braking = rig.durations_h.braking * 3600;
  const total = setUp + free + braking, t = rig.t_s || 0;
  const parts = [["set-up", 0, setUp], ["free roll", setUp, free], ["braking", setUp + free, braking]];
  bar.replaceChildren(...parts.map(([name, from, length]) => {
    const cell = element("div");
    cell.style.width = `${(100 * length) / total}%`;
    cell.title = `${name}: ${hours(length)}`;   // a label too long for its part is cut, and its whole name is here
    const fill = element("i");
    fill.style.width = `${Math.min(Math.max((t - from) / length, 0), 1) * 100}%`;
    cell.append(fill, element("span", name));
    return cell;
  }));
  const left = Math.max(total - t, 0), speed = rig.clock.simulated ? rig.clock.speed : 1;
  const eta = new Date(Date.now() + (left / speed) * 1000).toLocaleTimeString();
  const phaseLength = { "free-roll": free, braking }[rig.phase], inPhase = rig.phase_t_s || 0;
  const phase = phaseLength === undefined ? `${rig.phase} (set-up)`
    : `${rig.phase}: ${hours(inPhase)} of ${hours(phaseLength)} done, ${hours(Math.max(phaseLength - inPhase, 0))} left`;
  $("#progress-text").textContent = `${phase} · the whole test: ${hours(t)} of ${hours(total)} ` +
    `(${Math.min(100, (100 * t) / total).toFixed(0)} %), ends about ${eta}`;
}

async function pollRig() {
  try {
    const rig = await apiJson("/rig");
    $("#connection").textContent = "";
    showRig(rig);
    if (rig.state === "running" && rig.run_id !== live.runId) follow(rig.run_id);
  } catch (err) {
    if (!(err instanceof AuthError)) $("#connection").textContent = `the service does not answer (${err.message})`;
  }
}

// -- start and abort --------------------------------------------------------------------------
function fillForm() {
  const form = $("#start-form");
  form.wheel.replaceChildren(...protocol.wheels.map((w) => element("option", w)));
  form.braking_power_w.placeholder = `0 < P ≤ ${protocol.max_braking_power_w}`;
  form.free_roll_h.placeholder = `default ${protocol.free_roll_h}`;
  form.braking_h.placeholder = `default ${protocol.braking_h}`;
  form.operator.maxLength = protocol.operator_max_chars;
  form.notes.maxLength = protocol.notes_max_chars;
}

async function start(event) {
  event.preventDefault();
  const form = event.target, number = (v) => (v === "" ? null : Number(v));
  form.querySelectorAll(".field-error").forEach((e) => { e.textContent = ""; });
  const message = $("#start-message");
  message.textContent = "starting…";
  message.className = "";
  const body = { wheel: form.wheel.value, braking_power_w: number(form.braking_power_w.value),
    free_roll_h: number(form.free_roll_h.value), braking_h: number(form.braking_h.value),
    operator: form.operator.value, notes: form.notes.value };
  let response;
  try {
    response = await api("/runs", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  } catch (err) {
    message.textContent = err instanceof AuthError ? "" : `the service does not answer (${err.message})`;
    return;
  }
  const answer = await response.json();
  if (response.status === 201) {
    message.textContent = `started ${answer.id}`;
    $("#expected").textContent = answer.expected ? `${answer.expected.words} (a model estimate, not a safety function)` : "";
    follow(answer.id);
    pollRig();
    return;
  }
  message.className = "error";
  const fields = answer.fields || {};
  if (Array.isArray(answer.detail)) {   // the API's own type checks: [{loc: ["body", field], msg}]
    answer.detail.forEach((d) => { fields[d.loc[d.loc.length - 1]] = d.msg; });
  }
  let shown = 0;
  for (const [field, text] of Object.entries(fields)) {
    const slot = form.querySelector(`.field-error[data-field="${field}"]`);
    if (slot) { slot.textContent = text; shown += 1; }
  }
  message.textContent = shown ? `not started (${response.status}): see the fields above`
    : `not started (${response.status}): ${typeof answer.detail === "string" ? answer.detail : JSON.stringify(answer.detail)}`;
}

// what the model expects of the test as the form is filled in (a model estimate, not a safety function)
let expectedTimer = null;
function askExpected() {
  clearTimeout(expectedTimer);
  expectedTimer = setTimeout(async () => {
    const form = $("#start-form"), power = form.braking_power_w.value;
    const watts = Number(power);   // outside the rig's range the start refuses it by field: no estimate to ask for
    if (power === "" || !(watts > 0 && watts <= protocol.max_braking_power_w)) { $("#expected").textContent = ""; return; }
    const query = new URLSearchParams({ wheel: form.wheel.value, braking_power_w: power });
    if (form.braking_h.value !== "") query.set("braking_h", form.braking_h.value);
    try {
      const response = await api(`/expected?${query}`);
      const answer = await response.json();
      $("#expected").textContent = response.ok ? `${answer.words} (a model estimate, not a safety function)` : "";
    } catch (err) {
      if (!(err instanceof AuthError)) $("#expected").textContent = "";
    }
  }, 300);
}

async function abortRun() {
  const runId = live.rig && live.rig.run_id;
  if (!runId || !confirm(`Stop run ${runId} now? The rig makes its safe stop: brake released, load off, drive stopped.`)) return;
  try {
    await apiJson(`/runs/${encodeURIComponent(runId)}/abort`, { method: "POST" });
    $("#outcome").textContent = "safe stop requested…";
  } catch (err) {
    if (!(err instanceof AuthError)) $("#outcome").textContent = `abort failed: ${err.message}`;
  }
}

// -- runs and a finished run --------------------------------------------------------------------
// the Runs page reads the catalog (every stored run of this rig and of the lab's store): filtered, sorted, paged
const RUNS_PAGE = 50;
const RUN_COLUMNS = [   // [catalog column, heading, cell]
  ["run_id", "Run", (r) => runLink(r)],
  ["rig", "Rig"], ["source", "Source"], ["wheel", "Wheel"],
  ["braking_power_w", ["Power", "braking_power_w"], (r) => num(r.braking_power_w, 0)],
  ["outcome", "Outcome", (r) => outcomeCell(r)], ["reason", "Reason"],
  ["started_utc", "Started (UTC)", (r) => (r.started_utc || "").slice(0, 16).replace("T", " ")],
  ["shoe_max_c", ["Shoe max", "shoe_c"], (r) => num(r.shoe_max_c, 1)],
  ["tyre_avg_max_c", ["Tyre avg max", "tyre_avg_c"], (r) => num(r.tyre_avg_max_c, 1)],
  ["limit_trip_after_brake_on_s", "Limit after brake-on (h:mm)", (r) => r.limit_trip_after_brake_on_s === null ? "—"
    : `${r.limit_tripped} ${hmm(r.limit_trip_after_brake_on_s)}`],
  ["free_roll_power_w", ["Free-roll losses", "free_roll_power_w"], (r) => num(r.free_roll_power_w, 0)],
  ["braking_power_drift_w", ["Power drift", "braking_power_w"], (r) => num(r.braking_power_drift_w, 0)],
];
const runsState = { order: "started_utc", desc: true, offset: 0, selected: new Set(), total: 0 };

function num(v, digits) {
  const cell = element("td", fmt(v, digits), "num");
  if (v !== null && v !== undefined) cell.dataset.value = String(v);
  return cell;
}
function runLink(r) {
  const cell = element("td"), link = element("a", r.run_id);
  link.href = `#run=${encodeURIComponent(r.run_id)}`;
  cell.append(link);
  return cell;
}
function outcomeCell(r) {
  const cell = element("td", r.outcome ?? "", `outcome-${r.outcome}`);
  if (r.drills) cell.append(element("span", "drill", "badge"));
  return cell;
}
const runKey = (r) => `${r.rig}/${r.run_id}`;

function runsHead() {
  const head = $("#runs thead tr");
  if (head.children.length) return;
  head.append(element("th", "✓"));
  for (const [column, title] of RUN_COLUMNS) {
    const th = element("th", heading(title));
    th.dataset.sort = column;
    th.addEventListener("click", () => {
      runsState.desc = runsState.order === column ? !runsState.desc : true;   // newest, hottest, longest first
      runsState.order = column;
      runsState.offset = 0;
      showRuns();
    });
    head.append(th);
  }
}

function runsQuery() {
  const form = $("#runs-filter"), query = new URLSearchParams();
  for (const name of ["rig", "wheel", "braking_power_w", "outcome", "source", "drills", "since", "until"]) {
    if (form[name].value !== "") query.set(name, form[name].value);
  }
  if (form.until.value) {   // "to" a day includes that day
    const next = new Date(`${form.until.value}T00:00:00Z`);
    next.setUTCDate(next.getUTCDate() + 1);
    query.set("until", next.toISOString().slice(0, 10));
  }
  query.set("order_by", runsState.order);
  query.set("desc", String(runsState.desc));
  query.set("offset", String(runsState.offset));
  query.set("limit", String(RUNS_PAGE));
  return query;
}

async function showRuns() {
  runsHead();
  const wheels = $("#runs-filter").wheel;
  if (wheels.options.length === 1 && protocol) wheels.append(...protocol.wheels.map((w) => element("option", w)));
  $("#runs-message").textContent = "";
  let answer;
  try {
    answer = await apiJson(`/catalog/runs?${runsQuery()}`);
  } catch (err) {
    if (!(err instanceof AuthError)) $("#runs-message").textContent = `the runs cannot be read: ${err.message}`;
    return;
  }
  const rows = answer.rows.map((values) => Object.fromEntries(answer.columns.map((c, i) => [c, values[i]])));
  runsState.total = answer.total;
  const rig = await apiJson("/rig").catch(() => null);   // the test running now is not stored yet: shown above
  const running = [];
  if (rig && rig.state === "running" && runsState.offset === 0 && !rows.some((r) => r.run_id === rig.run_id)) {
    const row = element("tr", undefined, "running"), cell = element("td"), link = element("a", rig.run_id);
    link.href = "/#";
    cell.append(link);
    const note = element("td", `running now (${rig.phase}): stored when it ends`);
    note.colSpan = RUN_COLUMNS.length - 1;
    row.append(element("td"), cell, note);
    running.push(row);
  }
  $("#runs tbody").replaceChildren(...running, ...rows.map((r) => {
    const row = element("tr"), pick = element("input"), first = element("td");
    pick.type = "checkbox";
    pick.dataset.run = runKey(r);
    pick.checked = runsState.selected.has(runKey(r));
    pick.addEventListener("change", () => {
      if (pick.checked) runsState.selected.add(runKey(r)); else runsState.selected.delete(runKey(r));
      selectionChanged();
    });
    first.append(pick);
    row.dataset.run = r.run_id;
    row.append(first, ...RUN_COLUMNS.map(([column, , cell]) => {
      const made = cell ? cell(r) : r[column] ?? "";
      return typeof made === "string" ? element("td", made) : made;
    }));
    return row;
  }));
  for (const th of document.querySelectorAll("#runs th[data-sort]")) {
    th.classList.toggle("sorted", th.dataset.sort === runsState.order);
    th.classList.toggle("asc", th.dataset.sort === runsState.order && !runsState.desc);
  }
  const from = answer.total ? runsState.offset + 1 : 0, to = runsState.offset + rows.length;
  $("#runs-page").textContent = `${from}–${to} of ${answer.total}`;
  $("#runs-count").textContent = `(${answer.total} stored)`;
  $("#runs-prev").disabled = runsState.offset === 0;
  $("#runs-next").disabled = to >= answer.total;
  selectionChanged();
}

function selectionChanged() {
  const n = runsState.selected.size, button = $("#compare-selected");
  button.disabled = n < 1 || n > 20;
  button.textContent = n > 20 ? `Compare selected (${n}: at most 20)` : `Compare selected (${n})`;
}

// -- the compare view -----------------------------------------------------------------------------
const PALETTE = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
  "#7f7f7f", "#003f5c", "#a05195", "#f95d6a", "#665191", "#2f4b7c", "#1a7f37", "#edae49", "#00798c", "#6a4c93", "#000000"];
const CHANNELS = ["shoe_c", "beam_c", "rim_c", "tyre_avg_c", "tyre_max_c", "braking_power_w"];   // /compare's
const FIGURE_COLUMNS = [["rig", "Rig"], ["source", "Source"], ["wheel", "Wheel"],
  ["braking_power_w", ["Power", "braking_power_w"], 0], ["outcome", "Outcome"], ["shoe_max_c", ["Shoe max", "shoe_c"], 1],
  ["beam_max_c", ["Beam max", "beam_c"], 1], ["rim_max_c", ["Rim max", "rim_c"], 1],
  ["tyre_avg_max_c", ["Tyre avg max", "tyre_avg_c"], 1], ["tyre_max_max_c", ["Tyre max max", "tyre_max_c"], 1],
  ["limit_trip_after_brake_on_s", "Limit after brake-on (h:mm)", "hmm"],
  ["free_roll_power_w", ["Free-roll losses", "free_roll_power_w"], 0],
  ["braking_power_drift_w", ["Power drift", "braking_power_w"], 0], ["prediction_error_s", "Model error (min)", "min"]];
// a heading: plain text, or [words, the run-folder column whose unit (the schema's) it is in]
const heading = (title) => (Array.isArray(title) ? `${title[0]} (${unit(title[1])})` : title);
const compareState = { chart: null };

async function showCompare(ids) {
  const select = $("#compare-channel");
  if (!select.options.length) {
    select.append(...CHANNELS.map((value) => { const o = element("option", label(value)); o.value = value; return o; }));
    select.addEventListener("change", () => showCompare(compareIds()));
  }
  const started = performance.now();
  const query = new URLSearchParams({ ids, channel: select.value, points: "2000" });
  $("#compare-missing").textContent = "";
  let view;
  try {
    view = await apiJson(`/compare?${query}`);
  } catch (err) {
    if (!(err instanceof AuthError)) $("#compare-missing").textContent = `cannot compare: ${err.message}`;
    return;
  }
  const fetched = performance.now();
  $("#compare-title").textContent = `Compare ${view.runs.length} run${view.runs.length === 1 ? "" : "s"}: ${label(view.channel)}`;
  $("#compare-link").href = `/?compare=${encodeURIComponent(ids)}`;
  if (view.missing.length) {
    $("#compare-missing").textContent = `not in the store: ${view.missing.join(", ")} (a wrong id, or a run not stored yet)`;
  }
  drawCompare(view);
  compareTable(view);
  requestAnimationFrame(() => {   // drawn: bench/compare.py reads this
    stats.compare = { runs: view.runs.length, points: view.grid_s.length, fetchMs: fetched - started,
      drawMs: performance.now() - fetched, totalMs: performance.now() - started };
    $("#compare-plot").dataset.drawn = String(view.runs.length);
  });
}

function drawCompare(view) {
  const container = $("#compare-plot"), u = view.unit;
  container.replaceChildren();
  const series = [{ label: "since brake-on", value: (p, v) => (v === null ? "—" : hmm(v)) }], data = [view.grid_s];
  view.runs.forEach((r, i) => {
    const colour = PALETTE[i % PALETTE.length];
    series.push({ label: `${r.run_id}`, stroke: colour, width: 1.5, spanGaps: true, scale: "y" });
    data.push(r.values);
    if (r.model) {
      series.push({ label: `${r.run_id} (model)`, stroke: colour, dash: [6, 4], width: 1, scale: "y" });
      data.push(r.model);
    }
  });
  const limits = [...new Set(view.runs.map((r) => r.limit).filter((v) => v !== null))];
  const plot = new uPlot({
    width: Math.max(container.clientWidth - 2, 400), height: 460,
    scales: { x: { time: false }, y: { range: (p, lo, hi) => [Math.min(lo ?? 0, 0), Math.ceil(Math.max(hi ?? 0, ...limits) * 1.08 / 10) * 10] } },
    axes: [timeAxis("time since brake-on (h:mm)"), { scale: "y", label: `${label(view.channel)} (${u})` }],
    series,
    hooks: { draw: [(p) => {
      const { ctx, bbox } = p, dpr = devicePixelRatio || 1;
      ctx.save();
      ctx.font = `${11 * dpr}px sans-serif`;
      ctx.strokeStyle = ctx.fillStyle = "#b42318";
      ctx.setLineDash([2 * dpr, 3 * dpr]);
      for (const value of limits) {
        const y = p.valToPos(value, "y", true);
        ctx.beginPath(); ctx.moveTo(bbox.left, y); ctx.lineTo(bbox.left + bbox.width, y); ctx.stroke();
        const text = `limit ${value} ${u}`;
        ctx.fillText(text, bbox.left + bbox.width - ctx.measureText(text).width - 4 * dpr, y - 3 * dpr);
      }
      ctx.restore();
    }] },
  }, data, container);
  compareState.chart = plot;
  resizeWith(container, plot);
}

function compareTable(view) {
  const head = element("tr");
  head.append(element("th", "Run"), ...FIGURE_COLUMNS.map(([, title]) => element("th", heading(title))));
  $("#compare-table thead").replaceChildren(head);
  $("#compare-table tbody").replaceChildren(...view.runs.map((r, i) => {
    const row = element("tr"), first = element("td"), link = element("a", r.run_id);
    link.href = `#run=${encodeURIComponent(r.run_id)}`;
    link.style.color = PALETTE[i % PALETTE.length];
    first.append(link);
    row.dataset.run = r.run_id;
    row.append(first, ...FIGURE_COLUMNS.map(([column, , digits]) => {
      const v = r[column];
      let cell;
      if (digits === "hmm") cell = element("td", v === null ? "—" : `${r.limit_tripped} ${hmm(v)}`, "num");
      else if (digits === "min") cell = element("td", v === null ? "—" : (v / 60).toFixed(1), "num");
      else if (digits !== undefined) cell = element("td", fmt(v, digits), "num");
      else cell = element("td", v ?? "", column === "outcome" ? `outcome-${v}` : "");
      cell.dataset.column = column;
      if (v !== null && v !== undefined) cell.dataset.value = String(v);
      return cell;
    }));
    return row;
  }));
}

async function download(runId, name, path) {
  const response = await api(path || `/runs/${encodeURIComponent(runId)}/files/${name}`);
  if (!response.ok) {
    const body = await response.json().catch(() => ({}));
    throw new Error(body.detail || response.statusText);
  }
  const link = element("a");
  link.href = URL.createObjectURL(await response.blob());
  link.download = (response.headers.get("content-disposition") || "").match(/filename="?([^";]+)"?/)?.[1] || name.split("/").pop();
  link.click();
  setTimeout(() => URL.revokeObjectURL(link.href), 30000);
}

async function exportRun(runId, kind) {
  const message = $("#export-message"), id = encodeURIComponent(runId);
  message.textContent = `making ${kind}…`;
  const path = kind === "report" ? `/runs/${id}/report` : `/runs/${id}/export?format=${kind}`;
  try {
    await download(runId, `${runId}.${kind}`, path);
    message.textContent = `${kind}: downloaded`;
  } catch (err) {
    if (!(err instanceof AuthError)) message.textContent = `${kind} failed: ${err.message}`;
  }
}

function fileLink(runId, file) {
  const item = element("li"), button = element("a", file.name);
  button.href = "#";
  button.dataset.file = file.name;
  button.addEventListener("click", (e) => { e.preventDefault(); download(runId, file.name); });
  item.append(button, ` ${(file.bytes / 1024).toFixed(1)} kB`);
  return item;
}

async function showRun(runId) {
  const [view, files] = await Promise.all([apiJson(`/runs/${encodeURIComponent(runId)}/series?points=${HISTORY_POINTS}`),
    apiJson(`/runs/${encodeURIComponent(runId)}/files`)]);
  const meta = view.run;
  $("#run-title").textContent = `Run ${meta.id}`;
  const predicted = meta.prediction_at_brake_on;
  const words = [`${meta.wheel} at ${meta.setpoints.braking_power_w} W`, `operator ${meta.operator || "—"}`,
    `${meta.outcome}${meta.abort_reason ? `: ${meta.abort_reason}` : ""}`];
  if (meta.abort_t_s !== null && meta.abort_t_s !== undefined) words.push(`stopped at ${clock(meta.abort_t_s)} test time`);
  if (predicted) words.push(`model at brake-on: ${predicted.limit === null ? "no limit" : `${predicted.limit} limit after ${hours(predicted.limit_in_s)} of braking`}`);
  $("#run-summary").textContent = words.join(" · ");
  $("#run-summary").className = `outcome-${meta.outcome}`;
  const chart = new Chart($("#run-plot"), meta.limits);
  chart.trace.load(view.series);
  chart.marks = view.phases.map((p) => ({ t_s: p.t_s, label: p.phase }))
    .concat(view.events.filter((e) => MARKED.has(e.kind)).map((e) => ({ t_s: e.t_s, label: e.kind, fault: true })));
  chart.schedule();
  const events = $("#run-events");
  events.replaceChildren();
  addEvents(events, view.phases, view.events);
  $("#run-exports").hidden = meta.outcome === "running";   // exports and reports read finished runs
  $("#run-exports").dataset.run = meta.id;
  const top = files.filter((f) => !f.name.includes("/")), camera = files.filter((f) => f.name.includes("/"));
  const list = $("#run-files");
  list.replaceChildren(...top.map((f) => fileLink(meta.id, f)));
  if (camera.length) {
    const more = element("details"), items = element("ul");
    more.append(element("summary", `camera exports (${camera.length})`), items);
    items.append(...camera.map((f) => fileLink(meta.id, f)));
    const li = element("li");
    li.append(more);
    list.append(li);
  }
}

// -- log in and routes --------------------------------------------------------------------------
function showLogin(message) {
  token = null;
  sessionStorage.removeItem(TOKEN_KEY);
  if (live.controller) live.controller.abort();
  live.runId = null;
  for (const id of VIEWS) $(id).hidden = true;
  $("#logout").hidden = true;
  $("#login").hidden = false;
  $("#login-message").textContent = message || "";
}

async function logIn(candidate) {
  token = candidate;
  try {
    protocol = await apiJson("/protocol");
  } catch (err) {
    if (!(err instanceof AuthError)) showLogin(`The service does not answer: ${err.message}`);
    return false;
  }
  sessionStorage.setItem(TOKEN_KEY, token);
  $("#login").hidden = true;
  $("#logout").hidden = false;
  fillForm();
  try {   // what this user may do: a viewer sees no start form, but may abort (a safe stop is everyone's)
    const me = await apiJson("/whoami");
    $("#whoami").textContent = `${me.name} (${me.role})`;
    $("#start-form").hidden = $("#start-title").hidden = !me.may_start;
    $("#viewer-note").hidden = me.may_start;
  } catch (err) {
    if (err instanceof AuthError) return false;
  }
  return true;
}

// a link with the token (#token=…): kept for the session and taken out of the address bar; true if there was one
function takeToken() {
  const fragment = location.hash.match(/^#token=(.+)$/);
  if (!fragment) return false;
  token = decodeURIComponent(fragment[1]);
  history.replaceState(null, "", location.pathname + location.search);   // a compare link keeps its runs
  return true;
}

const VIEWS = ["#live-view", "#runs-view", "#run-view", "#compare-view"];
const compareIds = () => new URLSearchParams(location.search).get("compare");

async function route() {
  if (takeToken()) {   // the link opened in a tab already on another page: log in with it, then its view
    if (!(await logIn(token))) return;
  }
  if (!token) return;
  const hash = location.hash, runMatch = hash.match(/^#run=(.+)$/);
  const view = hash === "#runs" ? "#runs-view" : runMatch ? "#run-view" : compareIds() ? "#compare-view" : "#live-view";
  for (const id of VIEWS) $(id).hidden = id !== view;
  try {
    if (view === "#runs-view") await showRuns();
    else if (view === "#run-view") await showRun(decodeURIComponent(runMatch[1]));
    else if (view === "#compare-view") await showCompare(compareIds());
    else await pollRig();
  } catch (err) {
    if (!(err instanceof AuthError)) $("#connection").textContent = err.message;
  }
}

async function main() {
  takeToken();
  $("#login-form").addEventListener("submit", async (e) => {
    e.preventDefault();
    if (await logIn($("#token").value.trim())) route();
  });
  $("#logout").addEventListener("click", () => showLogin("Logged out."));
  $("#start-form").addEventListener("submit", start);
  for (const name of ["wheel", "braking_power_w", "braking_h"]) $("#start-form")[name].addEventListener("input", askExpected);
  $("#abort").addEventListener("click", abortRun);
  $("#runs-filter").addEventListener("submit", (e) => { e.preventDefault(); runsState.offset = 0; showRuns(); });
  $("#runs-prev").addEventListener("click", () => { runsState.offset = Math.max(0, runsState.offset - RUNS_PAGE); showRuns(); });
  $("#runs-next").addEventListener("click", () => { runsState.offset += RUNS_PAGE; showRuns(); });
  $("#compare-selected").addEventListener("click", () => {
    location.href = `/?compare=${encodeURIComponent([...runsState.selected].join(","))}`;
  });
  for (const button of document.querySelectorAll("#run-exports button")) {
    button.addEventListener("click", () => exportRun($("#run-exports").dataset.run, button.dataset.export));
  }
  window.addEventListener("hashchange", route);
  setInterval(() => { if (token && !$("#live-view").hidden) pollRig(); }, 1000);
  if (!token) { showLogin(); return; }
  if (await logIn(token)) route();
}

main();
