// rig-daq dashboard: the live view: the rig panel, the progress bar, following a run, start and abort.
import {
  $, api, apiJson, AuthError, element, estimateWords, fmt, HISTORY_POINTS, hours, label, MARKED, READINGS,
  readStream, session, unit
} from "./core.js";
import { addEvent, addEvents, Chart } from "./chart.js";

// -- live view --------------------------------------------------------------------------------
export const live = { runId: null, chart: null, controller: null, rig: null };

export async function follow(runId) {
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
      const by = d.aborted_by ? ` by ${d.aborted_by.name}${d.aborted_by.role ? ` (${d.aborted_by.role})` : ""}` : "";
      const reason = d.abort_reason ? `: ${d.abort_reason}${by}` : "";
      $("#outcome").textContent = `Run ${d.id} ${d.outcome}${reason}`;
      $("#outcome").className = `outcome-${d.outcome}`;
      // the start's words were about that test: gone with it (the form's next values ask anew)
      if ($("#start-message").textContent.includes(d.id)) $("#start-message").textContent = "";
      $("#expected").textContent = "";
    }
    c.schedule();
  };
  try {
    await readStream(`/runs/${encodeURIComponent(runId)}/stream?points=${HISTORY_POINTS}`, onEvent, live.controller.signal);
  } catch (err) {
    if (err.name !== "AbortError" && !(err instanceof AuthError)) $("#connection").textContent = `stream broke: ${err.message}`;
  }
}

export function showRig(rig) {
  live.rig = rig;
  $("#plc-link").textContent = rig.plc_link === null ? "—" : rig.plc_link ? "connected" : "LOST";
  $("#clock").textContent = rig.clock.simulated
    ? `simulated ×${rig.clock.speed}${rig.clock.plant ? `, ${rig.clock.plant} plant` : ""}` : "real time";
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
  const busy = rig.state === "running";   // one test at a time
  const button = $("#start-form button[type=submit]");
  button.disabled = busy;
  button.title = busy ? "a test is running: one at a time" : "";
}

export function showProgress(rig) {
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
  for (const name of bar.querySelectorAll("span")) {   // a name its part cannot hold is left out, not cut ("set-")
    name.hidden = name.scrollWidth > name.clientWidth + 1;
  }
  const left = Math.max(total - t, 0), speed = rig.clock.simulated ? rig.clock.speed : 1;
  const eta = new Date(Date.now() + (left / speed) * 1000).toLocaleTimeString();
  const phaseLength = { "free-roll": free, braking }[rig.phase], inPhase = rig.phase_t_s || 0;
  const phase = phaseLength === undefined ? `${rig.phase} (set-up)`
    : `${rig.phase}: ${hours(inPhase)} of ${hours(phaseLength)} done, ${hours(Math.max(phaseLength - inPhase, 0))} left`;
  $("#progress-text").textContent = `${phase} · the whole test: ${hours(t)} of ${hours(total)} ` +
    `(${Math.min(100, (100 * t) / total).toFixed(0)} %), ends about ${eta}`;
}

export async function pollRig() {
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
export function fillForm() {
  const form = $("#start-form");
  form.wheel.replaceChildren(...session.protocol.wheels.map((w) => element("option", w)));
  form.braking_power_w.placeholder = `0 < P ≤ ${session.protocol.max_braking_power_w}`;
  form.free_roll_h.placeholder = `default ${session.protocol.free_roll_h}`;
  form.braking_h.placeholder = `default ${session.protocol.braking_h}`;
  form.operator.maxLength = form.specimen.maxLength = session.protocol.operator_max_chars;
  form.notes.maxLength = session.protocol.notes_max_chars;
}

export async function start(event) {
  event.preventDefault();
  const form = event.target, number = (v) => (v === "" ? null : Number(v));
  form.querySelectorAll(".field-error").forEach((e) => { e.textContent = ""; });
  const message = $("#start-message");
  message.textContent = "starting…";
  message.className = "";
  const body = { wheel: form.wheel.value, braking_power_w: number(form.braking_power_w.value),
    free_roll_h: number(form.free_roll_h.value), braking_h: number(form.braking_h.value),
    operator: form.operator.value, specimen: form.specimen.value, notes: form.notes.value };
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
export let expectedTimer = null;
export function askExpected() {
  clearTimeout(expectedTimer);
  expectedTimer = setTimeout(async () => {
    const form = $("#start-form"), power = form.braking_power_w.value;
    const watts = Number(power);   // outside the rig's range the start refuses it by field: no estimate to ask for
    if (power === "" || !(watts > 0 && watts <= session.protocol.max_braking_power_w)) { $("#expected").textContent = ""; return; }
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

export async function abortRun() {
  const runId = live.rig && live.rig.run_id;
  if (!runId || !confirm(`Stop run ${runId} now? The rig makes its safe stop: brake released, load off, drive stopped.`)) return;
  try {
    await apiJson(`/runs/${encodeURIComponent(runId)}/abort`, { method: "POST" });
    $("#outcome").textContent = "safe stop requested…";
  } catch (err) {
    if (!(err instanceof AuthError)) $("#outcome").textContent = `abort failed: ${err.message}`;
  }
}
