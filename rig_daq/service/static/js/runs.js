// rig-daq dashboard: the Runs page (filters, sort, pages) and a finished run's page (files, exports, report).
import {
  $, api, apiJson, AuthError, clock, element, fmt, HISTORY_POINTS, hmm, hours, isSimulated, label, MARKED, session,
  simulatedBadge, stats
} from "./core.js";
import { addEvents, Chart } from "./chart.js";
import { heading } from "./compare.js";

// -- runs and a finished run --------------------------------------------------------------------
// the Runs page reads the catalog (every stored run of this rig and of the lab's store): filtered, sorted, paged
export const RUNS_PAGE = 50;
export const RUN_COLUMNS = [   // [catalog column, heading, cell]
  ["run_id", "Run", (r) => runLink(r)],
  ["rig", "Rig"], ["source", "Source"], ["wheel", "Wheel"],
  ["braking_power_w", ["Power", "braking_power_w"], (r) => num(r.braking_power_w, 0)],
  ["outcome", "Outcome", (r) => outcomeCell(r)], ["reason", "Reason", (r) => reasonCell(r)],
  ["started_utc", "Started (UTC)", (r) => (r.started_utc || "").slice(0, 16).replace("T", " ")],
  ["shoe_max_c", ["Shoe max", "shoe_c"], (r) => num(r.shoe_max_c, 1)],
  ["tyre_avg_max_c", ["Tyre avg max", "tyre_avg_c"], (r) => num(r.tyre_avg_max_c, 1)],
  ["limit_trip_after_brake_on_s", "Limit after brake-on (h:mm)", (r) => r.limit_trip_after_brake_on_s === null ? "—"
    : `${r.limit_tripped} ${hmm(r.limit_trip_after_brake_on_s)}`],
  ["free_roll_power_w", ["Free-roll losses", "free_roll_power_w"], (r) => num(r.free_roll_power_w, 0)],
  ["braking_power_drift_w", ["Power drift", "braking_power_w"], (r) => num(r.braking_power_drift_w, 0)],
];
export const runsState = { order: "started_utc", desc: true, offset: 0, selected: new Set(), total: 0 };

export function num(v, digits) {
  const cell = element("td", fmt(v, digits), "num");
  if (v !== null && v !== undefined) cell.dataset.value = String(v);
  return cell;
}
export function runLink(r) {
  const cell = element("td"), link = element("a", r.run_id);
  link.href = `#run=${encodeURIComponent(r.run_id)}`;
  cell.append(link);
  return cell;
}
export function outcomeCell(r) {
  const cell = element("td", r.outcome ?? "", `outcome-${r.outcome}`);
  if (r.drills) cell.append(element("span", "drill", "badge"));
  return cell;
}
export function reasonCell(r) {   // one line; the whole reason on hover
  const cell = element("td", r.reason ?? "", "reason");
  if (r.reason) cell.title = r.reason;
  return cell;
}
export const runKey = (r) => `${r.rig}/${r.run_id}`;

export function runsHead() {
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

export const FILTERS = ["rig", "wheel", "braking_power_w", "outcome", "source", "drills", "since", "until"];

// the filters as the address says them (#runs?wheel=dual-steel&outcome=aborted): a filtered list can be linked
export function filtersFromAddress() {
  const form = $("#runs-filter"), given = new URLSearchParams(location.hash.replace(/^#runs\??/, ""));
  const wheels = form.wheel;
  if (wheels.options.length === 1 && session.protocol) wheels.append(...session.protocol.wheels.map((w) => element("option", w)));
  for (const name of FILTERS) form[name].value = given.get(name) ?? "";
}

export function filtersToAddress() {
  const form = $("#runs-filter"), query = new URLSearchParams();
  for (const name of FILTERS) if (form[name].value !== "") query.set(name, form[name].value);
  const hash = query.toString() ? `#runs?${query}` : "#runs";
  if (location.hash !== hash) history.replaceState(null, "", `${location.pathname}${location.search}${hash}`);
}

export function runsQuery() {
  const form = $("#runs-filter"), query = new URLSearchParams();
  for (const name of FILTERS) {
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

export async function showRuns() {
  runsHead();
  const wheels = $("#runs-filter").wheel;
  if (wheels.options.length === 1 && session.protocol) wheels.append(...session.protocol.wheels.map((w) => element("option", w)));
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
  $("#runs-count").textContent = answer.stored !== answer.total ? `(${answer.total} of ${answer.stored} stored match)`
    : `(${answer.total} stored)`;
  $("#runs-prev").disabled = runsState.offset === 0;
  $("#runs-next").disabled = to >= answer.total;
  selectionChanged();
  stats.runsShown += 1;
}

export function selectionChanged() {
  const n = runsState.selected.size, button = $("#compare-selected");
  button.disabled = n < 1 || n > 20;
  button.textContent = n > 20 ? `Compare selected (${n}: at most 20)` : `Compare selected (${n})`;
}


export async function download(runId, name, path) {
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

export async function exportRun(runId, kind) {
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

export function fileLink(runId, file) {
  const item = element("li"), button = element("a", file.name);
  button.href = "#";
  button.dataset.file = file.name;
  button.addEventListener("click", (e) => { e.preventDefault(); download(runId, file.name); });
  item.append(button, ` ${(file.bytes / 1024).toFixed(1)} kB`);
  return item;
}

export async function showRun(runId) {
  const [view, files] = await Promise.all([apiJson(`/runs/${encodeURIComponent(runId)}/series?points=${HISTORY_POINTS}`),
    apiJson(`/runs/${encodeURIComponent(runId)}/files`)]);
  const meta = view.run;
  $("#run-title").textContent = `Run ${meta.id}`;
  const predicted = meta.prediction_at_brake_on;
  const words = [`${meta.wheel} at ${meta.setpoints.braking_power_w} W`, `operator ${meta.operator || "—"}`,
    `${meta.outcome}${meta.abort_reason ? `: ${meta.abort_reason}` : ""}${meta.aborted_by ? ` by ${meta.aborted_by.name}` : ""}`];
  if (meta.abort_t_s !== null && meta.abort_t_s !== undefined) words.push(`stopped at ${clock(meta.abort_t_s)} test time`);
  if (predicted) words.push(`model at brake-on: ${predicted.limit === null ? "no limit" : `${predicted.limit} limit after ${hours(predicted.limit_in_s)} of braking`}`);
  $("#run-summary").textContent = words.join(" · ");
  $("#run-simulated").replaceChildren(...(isSimulated(meta.source)
    ? [simulatedBadge(), ...(meta.plant ? [` · ${meta.plant} plant`] : [])] : []));
  $("#run-clock").textContent = meta.clock === "simulated" ? "The simulator's clock: the test's hours (the plot's axis) "
    + "ran in the minutes between the start and end on the wall clock (UTC in run.json); every time here is test time." : "";
  $("#run-summary").className = `outcome-${meta.outcome}`;
  const chart = new Chart($("#run-plot"), meta.limits, { model: false });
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
