// rig-daq dashboard: the plot: one row a second, the marks of phases and events, the limits.
import { clock, element, label, MAX_ROWS, resizers, SERIES, stats, timeAxis, unit } from "./core.js";

const TEMPS = SERIES.map((name, i) => [name, i]).filter(([name]) => name.endsWith("_c")).map(([, i]) => i);   // the °C series

// -- the plot ---------------------------------------------------------------------------------
// One row a second (the PLC's samples), with the latest thermocouple and camera values then.
export class Trace {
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

// one window resize listener per plot container (its plots: a panel or two): a new plot there replaces the old one's
export function resizeWith(container, plots) {
  const all = Array.isArray(plots) ? plots : [plots];
  const resize = () => all.forEach((plot) => plot.setSize({ width: Math.max(container.clientWidth - 2, 400), height: plot.height }));
  if (resizers.has(container)) window.removeEventListener("resize", resizers.get(container));
  resizers.set(container, resize);
  window.addEventListener("resize", resize);
  stats.resizeListeners = resizers.size;
}

// Two panels on one time axis: the temperatures with their limit lines above, the braking power below
// on an axis of its own from 0 W (on one plot, autoscale put 4 kW level with the 300 °C limit line).
export class Chart {
  constructor(container, limits, { model = true } = {}) {
    this.trace = new Trace();
    this.limits = limits;            // {brake_c, tyre_c}
    this.marks = [];                 // {t_s, label, fault}
    this.prediction = null;
    this.model = model;              // the model's dashed curves (the live plot); a finished run has none
    this.pending = false;
    this.started = null;
    this.modelPoints = 0;
    this.container = container;
    const temps = element("div", undefined, "panel-temps"), power = element("div", undefined, "panel-power");
    container.replaceChildren(temps, power);
    const brake = "#d1495b", tyre = "#30638e", width = Math.max(container.clientWidth - 2, 400);
    const sync = { key: `plot-${container.id}` };   // one cursor across the two panels
    const modelSeries = model ? [
      { label: `${label("shoe_c")} (model)`, scale: "C", stroke: brake, dash: [6, 4] },
      { label: `${label("tyre_avg_c")} (model)`, scale: "C", stroke: tyre, dash: [6, 4] },
    ] : [];
    this.temps = new uPlot({
      width, height: 340, cursor: { sync },
      scales: { x: { time: false }, C: { range: (u, lo, hi) => this.range(lo, hi) } },
      axes: [timeAxis(""), { scale: "C", label: unit("shoe_c") }],   // the time axis is named once, below
      series: [
        { label: "test time", value: (u, v) => (v === null ? "—" : clock(v)) },
        { label: label("shoe_c"), scale: "C", stroke: brake, width: 2 },
        { label: label("beam_c"), scale: "C", stroke: "#edae49" },
        { label: label("bolt_c"), scale: "C", stroke: "#9c6644" },
        { label: label("rim_c"), scale: "C", stroke: "#00798c" },
        { label: label("tyre_avg_c"), scale: "C", stroke: tyre, width: 2 },
        { label: label("tyre_max_c"), scale: "C", stroke: "#7a9cc6" },
        ...modelSeries,
      ],
      hooks: { draw: [(u) => this.overlay(u)] },
    }, this.tempData(), temps);
    this.power = new uPlot({
      width, height: 190, cursor: { sync },
      scales: { x: { time: false }, W: { range: (u, lo, hi) => [0, Math.max(Math.ceil(((hi ?? 0) * 1.15) / 500) * 500, 500)] } },
      axes: [timeAxis("test time (h:mm)"), { scale: "W", label: unit("braking_power_w") }],
      series: [
        { label: "test time", value: (u, v) => (v === null ? "—" : clock(v)) },
        { label: label("braking_power_w"), scale: "W", stroke: "#57606a", width: 1 },
      ],
      hooks: { draw: [(u) => { container.dataset.power = `${u.scales.W.min} ${u.scales.W.max}`; }] },   // (tests)
    }, this.powerData(), power);
    this.plot = this.temps;
    resizeWith(container, [this.temps, this.power]);
  }

  range(lo, hi) {
    const top = Math.max(hi ?? 0, this.limits.brake_c ?? 0, this.limits.tyre_c ?? 0);
    return [Math.min(lo ?? 0, 0), Math.ceil(top * 1.08 / 10) * 10];
  }

  // measured rows, then (live) the model's curve beyond the last of them
  tempData() {
    const tr = this.trace, n = tr.t.length, none = new Array(n).fill(null);
    const x = tr.t.slice(), cols = TEMPS.map((i) => tr.cols[i].slice()), shoe = none.slice(), tyre = none.slice();
    const p = this.prediction, last = n ? tr.t[n - 1] : -Infinity;
    this.modelPoints = 0;
    if (this.model && p && p.curve) {
      p.curve.t_from_now_s.forEach((dt, i) => {
        const t = p.t_s + dt;
        if (t <= last) return;
        x.push(t);
        cols.forEach((c) => c.push(null));
        shoe.push(p.curve.shoe_c[i]);
        tyre.push(p.curve.tyre_c[i]);
        this.modelPoints += 1;
      });
    }
    return this.model ? [x, ...cols, shoe, tyre] : [x, ...cols];
  }

  powerData() {   // on the temperatures' time axis, the model's stretch included (no power there)
    const temps = this.tempData(), n = this.trace.t.length, power = this.trace.cols[SERIES.indexOf("braking_power_w")];
    return [temps[0], temps[0].map((_, i) => (i < n ? power[i] : null))];
  }

  schedule() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.started = performance.now();
      this.temps.setData(this.tempData());
      this.power.setData(this.powerData());
      this.legend();
    });
  }

  legend() {   // a model curve is listed only while it is drawn
    if (!this.model) return;
    const rows = this.temps.root.querySelectorAll(".u-legend .u-series"), drawn = this.modelPoints > 1;
    [rows.length - 2, rows.length - 1].forEach((i) => { if (rows[i]) rows[i].style.display = drawn ? "" : "none"; });
  }

  overlay(u) {   // limit lines, phase changes and faults, drawn over the series
    const { ctx, bbox } = u, dpr = devicePixelRatio || 1, right = bbox.left + bbox.width;
    ctx.save();
    ctx.font = `${11 * dpr}px sans-serif`;
    for (const [value, name, color] of [[this.limits.brake_c, "brake limit", "#d1495b"], [this.limits.tyre_c, "tyre limit", "#30638e"]]) {
      if (value == null) continue;
      const y = u.valToPos(value, "C", true);
      ctx.strokeStyle = ctx.fillStyle = color;
      ctx.setLineDash([2 * dpr, 3 * dpr]);
      ctx.beginPath(); ctx.moveTo(bbox.left, y); ctx.lineTo(right, y); ctx.stroke();
      // at the right end, inside the plot (never on an axis tick); below its line when that is near the
      // top, where the phases are named
      const text = `${name} ${value} ${unit("shoe_c")}`, w = ctx.measureText(text).width;
      ctx.fillText(text, right - w - 6 * dpr, y < bbox.top + 40 * dpr ? y + 14 * dpr : y - 3 * dpr);
    }
    ctx.setLineDash([]);
    let labelledTo = -Infinity;   // a label only where it does not run into the one before
    for (const mark of this.marks) {
      const x = u.valToPos(mark.t_s, "x", true);
      if (!(x >= bbox.left && x <= right)) continue;
      ctx.strokeStyle = ctx.fillStyle = mark.fault ? "#b42318" : "#6e7781";
      ctx.beginPath(); ctx.moveTo(x, bbox.top); ctx.lineTo(x, bbox.top + bbox.height); ctx.stroke();
      const w = ctx.measureText(mark.label).width;
      const at = x + 3 * dpr + w <= right ? x + 3 * dpr : x - 3 * dpr - w;   // near the right edge: left of its line
      if (at > labelledTo) {
        ctx.fillText(mark.label, at, bbox.top + (mark.fault ? 26 : 12) * dpr);
        labelledTo = at + w + 6 * dpr;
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

export const EVENTS_SHOWN = 500;   // the newest; the run's events.csv has them all
// red for what stopped the test (a limit, a fault, a person's abort), amber for a warning; the rest plain
const STOPS = new Set(["limit", "fault"]);
export function eventClass(e) {
  const stopped = e.kind === "operator" && (e.message.startsWith("safe stop asked for") || e.message.startsWith("abort:"));
  if (STOPS.has(e.kind) || stopped) return `${e.kind} stop`;
  return e.kind;
}

// One order for every tab, oldest first: by test time, a phase first at a tie (it opens what follows),
// then as events.csv has them (the stream relays them in that order). An item that arrives late goes
// where that order puts it; the list follows its end while it is scrolled to the end.
export function addEvent(list, e, order = e.kind === "phase" ? 0 : 1) {
  const item = element("li", `${clock(e.t_s)}  ${e.kind}: ${e.message}`, eventClass(e));
  item.dataset.t = String(e.t_s);
  item.dataset.order = String(order);
  const atEnd = list.scrollTop + list.clientHeight >= list.scrollHeight - 4;
  let before = list.lastElementChild;
  while (before && (Number(before.dataset.t) > e.t_s
    || (Number(before.dataset.t) === e.t_s && Number(before.dataset.order) > order))) before = before.previousElementSibling;
  if (before) before.after(item); else list.prepend(item);
  while (list.children.length > EVENTS_SHOWN) list.firstElementChild.remove();
  if (atEnd) list.scrollTop = list.scrollHeight;
}

// a run's phases and other events as one list in time order (phases first at a tie: they open what follows)
export function addEvents(list, phases, events) {
  phases.map((p) => ({ t_s: p.t_s, kind: "phase", message: p.phase, order: 0 }))
    .concat(events.map((e) => ({ ...e, order: 1 })))
    .sort((a, b) => a.t_s - b.t_s || a.order - b.order)
    .forEach((e) => addEvent(list, e, e.order));
}
