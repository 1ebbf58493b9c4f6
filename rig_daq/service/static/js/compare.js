// rig-daq dashboard: runs side by side on one channel.
import { $, apiJson, AuthError, element, fmt, hmm, isSimulated, label, simulatedBadge, stats, timeAxis, unit } from "./core.js";
import { resizeWith } from "./chart.js";
import { compareIds } from "./main.js";

// -- the compare view -----------------------------------------------------------------------------
export const PALETTE = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
  "#7f7f7f", "#003f5c", "#a05195", "#f95d6a", "#665191", "#2f4b7c", "#1a7f37", "#edae49", "#00798c", "#6a4c93", "#000000"];
export const CHANNELS = ["shoe_c", "beam_c", "rim_c", "tyre_avg_c", "tyre_max_c", "braking_power_w"];   // /compare's
export const FIGURE_COLUMNS = [["rig", "Rig"], ["source", "Source"], ["wheel", "Wheel"],
  ["braking_power_w", ["Power", "braking_power_w"], 0], ["outcome", "Outcome"], ["shoe_max_c", ["Shoe max", "shoe_c"], 1],
  ["beam_max_c", ["Beam max", "beam_c"], 1], ["rim_max_c", ["Rim max", "rim_c"], 1],
  ["tyre_avg_max_c", ["Tyre avg max", "tyre_avg_c"], 1], ["tyre_max_max_c", ["Tyre max max", "tyre_max_c"], 1],
  ["limit_trip_after_brake_on_s", "Limit after brake-on (h:mm)", "hmm"],
  ["free_roll_power_w", ["Free-roll losses", "free_roll_power_w"], 0],
  ["braking_power_drift_w", ["Power drift", "braking_power_w"], 0], ["prediction_error_s", "Model error (min)", "min"]];
// a heading: plain text, or [words, the run-folder column whose unit (the schema's) it is in]
export const heading = (title) => (Array.isArray(title) ? `${title[0]} (${unit(title[1])})` : title);
export const compareState = { chart: null };

export async function showCompare(ids) {
  const select = $("#compare-channel");
  if (!select.options.length) {
    select.append(...CHANNELS.map((value) => { const o = element("option", label(value)); o.value = value; return o; }));
    const linked = new URLSearchParams(location.search).get("channel");   // a link names its channel
    if (CHANNELS.includes(linked)) select.value = linked;
    select.addEventListener("change", () => {
      const search = new URLSearchParams(location.search);
      search.set("channel", select.value);
      history.replaceState(null, "", `${location.pathname}?${search}${location.hash}`);   // the address is the view
      showCompare(compareIds());
    });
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
  $("#compare-link").href = `/?compare=${encodeURIComponent(ids)}&channel=${encodeURIComponent(view.channel)}`;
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

export function drawCompare(view) {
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

export function compareTable(view) {
  const head = element("tr");
  head.append(element("th", "Run"), ...FIGURE_COLUMNS.map(([, title]) => element("th", heading(title))));
  $("#compare-table thead").replaceChildren(head);
  $("#compare-table tbody").replaceChildren(...view.runs.map((r, i) => {
    const row = element("tr"), first = element("td"), link = element("a", r.run_id);
    link.href = `#run=${encodeURIComponent(r.run_id)}`;
    link.style.color = PALETTE[i % PALETTE.length];
    first.append(link);
    if (isSimulated(r.source)) first.append(" ", simulatedBadge());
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
