// rig-daq dashboard: the test plans (GET /plans) and one plan's matrix of cells (GET /plans/NAME): each cell's
// state and key figures linking to its run, "start next" for an operator (POST /runs {plan}), the fit once done.
import { $, api, apiJson, AuthError, element, fmt, session, stats, unit } from "./core.js";

export const planState = { name: null };

const STATUS_CLASS = { "to do": "todo", running: "running", done: "done", aborted: "aborted" };

export async function showPlans() {
  const plans = await apiJson("/plans");
  $("#plans-message").textContent = plans.length ? "" : "No plan yet: rig-daq plan new NAME --wheels … --powers … --data-dir DIR.";
  $("#plans tbody").replaceChildren(...plans.map((p) => {
    const row = element("tr"), cell = element("td"), link = element("a", p.name);
    link.href = `#plan=${encodeURIComponent(p.name)}`;
    cell.append(link);
    const total = Object.values(p.counts).reduce((a, b) => a + b, 0);
    const next = p.next ? `${p.next.wheel} at ${p.next.power_w} W, repeat ${p.next.repeat}` : fitWords(p.done);
    row.append(cell, element("td", `${p.counts.done} of ${total}`, "num"), element("td", String(p.counts.aborted), "num"),
      element("td", String(p.counts.running), "num"), element("td", next));
    return row;
  }));
}

function fitWords(done) {
  if (!done) return "every cell done; the fit is not made yet";
  if (done.outcome === "fitted") return `fitted: overall RMSE ${fmt(done.rmse_pct, 2)} %`;
  if (done.outcome === "fitting") return "every cell done: fitting…";
  return `not fitted: ${done.reason}`;
}

// one cell of the matrix: its state, the run (a link to its page), the maximum shoe and tyre and any trip
function cellEntry(c, next) {
  const entry = element("div", undefined, `cell ${STATUS_CLASS[c.status]}`);
  entry.dataset.status = c.status;
  entry.dataset.cell = `${c.wheel}|${c.power_w}|${c.repeat}`;
  const head = element("div", `#${c.repeat} ${c.status}`, "cell-status");
  if (next && next.wheel === c.wheel && next.power_w === c.power_w && next.repeat === c.repeat) {
    head.append(element("span", "next", "badge"));
  }
  entry.append(head);
  if (c.run_id) {
    const link = element("a", c.run_id);
    link.href = `#run=${encodeURIComponent(c.run_id)}`;
    entry.append(link);
  }
  const f = c.figures;
  if (f) {
    entry.append(element("div", `shoe max ${fmt(f.shoe_max_c)} ${unit("shoe_c")} · tyre max ${fmt(f.tyre_avg_max_c)} ${unit("tyre_avg_c")}`));
    if (f.trip) entry.append(element("div", `trip: ${f.trip}`, "trip"));
  }
  if (c.accepted) entry.append(element("div", `accepted by ${c.accepted.by}: ${c.accepted.reason}`, "muted"));
  if (c.status === "aborted") {
    entry.append(element("div", "runs again next unless its run is accepted as the cell's result", "muted"));
    if (session.mayStart) entry.append(acceptForm(c));
  }
  return entry;
}

// an operator takes an aborted cell's run as its result, saying why (the plan keeps the reason and who)
function acceptForm(c) {
  const form = element("form", undefined, "accept"), reason = element("input"), button = element("button", "Accept");
  reason.name = "reason";
  reason.placeholder = "why the run stands";
  reason.required = true;
  reason.maxLength = session.protocol.operator_max_chars;
  button.type = "submit";
  const said = element("span", "", "error");
  form.append(reason, " ", button, " ", said);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const response = await api(`/plans/${encodeURIComponent(planState.name)}/accept`, { method: "POST",
      headers: { "Content-Type": "application/json" }, body: JSON.stringify({ run_id: c.run_id, reason: reason.value }) });
    if (response.ok) { showPlan(planState.name); return; }
    const answer = await response.json().catch(() => ({}));
    said.textContent = typeof answer.detail === "string" ? answer.detail : `not accepted (${response.status})`;
  });
  return form;
}

// an operator typing a reason into the matrix: drawn anew, the words would be lost
export function typingInMatrix() {
  return Boolean(document.activeElement?.closest("#plan-matrix")
    || [...document.querySelectorAll("#plan-matrix form.accept input")].some((i) => i.value));
}

// ``poll``: the page's own refresh, which leaves the matrix alone while an operator types into it, also
// when the typing began while the plan was being fetched
export async function showPlan(name, { poll = false } = {}) {
  planState.name = name;
  let plan;
  try {
    plan = await apiJson(`/plans/${encodeURIComponent(name)}`);
  } catch (err) {
    if (!(err instanceof AuthError)) $("#plan-title").textContent = `Plan ${name}: ${err.message}`;
    return;
  }
  if (poll && typingInMatrix()) { stats.planPollsHeld += 1; return; }
  $("#plan-title").textContent = `Plan ${plan.name}`;
  const total = plan.cells.length;
  $("#plan-summary").textContent = `rig ${plan.rig} · ${plan.counts.done} of ${total} cells done · ${plan.counts.aborted} aborted · `
    + `${plan.free_roll_h} h free roll and ${plan.braking_h} h braking each · made ${plan.created_utc.slice(0, 16).replace("T", " ")} UTC`
    + (plan.created_by ? ` by ${plan.created_by}` : "");
  const head = element("tr");
  head.append(element("th", "Wheel \\ braking power"), ...plan.powers_w.map((p) => element("th", `${p} W`)));
  $("#plan-matrix thead").replaceChildren(head);
  $("#plan-matrix tbody").replaceChildren(...plan.wheels.map((wheel) => {
    const row = element("tr");
    row.append(element("th", wheel));
    for (const power of plan.powers_w) {
      const td = element("td");
      td.append(...plan.cells.filter((c) => c.wheel === wheel && c.power_w === power).map((c) => cellEntry(c, plan.next)));
      row.append(td);
    }
    return row;
  }));
  showNext(plan);
  const message = $("#plan-start-message");   // "started …" stands while its test runs, not after
  if (plan.counts.running === 0 && message.dataset.run && plan.cells.some((c) => c.run_id === message.dataset.run)) {
    message.textContent = "";
    delete message.dataset.run;
  }
  await showFit(plan);
}

function showNext(plan) {
  const next = plan.next, form = $("#plan-start"), confirm = $("#plan-confirm");
  const running = plan.cells.find((c) => c.status === "running");
  $("#plan-next").textContent = (running ? `Running: ${running.wheel} at ${running.power_w} W, repeat ${running.repeat}. ` : "")
    + (next ? `Next: cell ${next.cell} of ${plan.cells.length}, ${next.wheel} at ${next.power_w} W, repeat ${next.repeat}.`
      : running ? "" : "Every cell is done.");
  form.hidden = !next || running !== undefined || !session.mayStart;   // one test at a time
  if (!next) return;
  $("#plan-confirm-row").hidden = !next.wheel_changes;
  $("#plan-confirm-text").textContent = next.wheel_before
    ? `The ${next.wheel} wheel is mounted on the rig (the last test ran ${next.wheel_before}).`
    : `The ${next.wheel} wheel is mounted on the rig.`;
  if (form.dataset.wheel !== next.wheel) confirm.checked = false;   // a new wheel: asked again
  form.dataset.wheel = next.wheel;
  $("#plan-start-button").disabled = next.wheel_changes && !confirm.checked;
}

async function showFit(plan) {
  const fit = $("#plan-fit"), report = $("#plan-report");
  fit.textContent = plan.complete ? `Fit of the plan's runs: ${fitWords(plan.done)}` : "";
  if (!(plan.done && plan.done.outcome === "fitted")) { report.hidden = true; return; }
  if (report.dataset.plan === plan.name && report.dataset.utc === plan.done.utc) {   // read already
    report.hidden = false;
    return;
  }
  const response = await api(`/plans/${encodeURIComponent(plan.name)}/report/report.md`);
  report.textContent = response.ok ? await response.text() : `the report cannot be read (${response.status})`;
  report.dataset.plan = plan.name;
  report.dataset.utc = plan.done.utc;
  report.hidden = false;
}

export async function startNext(event) {
  event.preventDefault();
  const form = $("#plan-start"), message = $("#plan-start-message");
  const body = { plan: planState.name, operator: form.operator.value };
  if ($("#plan-confirm").checked || $("#plan-confirm-row").hidden) body.wheel = form.dataset.wheel;
  message.textContent = "starting…";
  message.className = "";
  const response = await api("/runs", { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body) });
  const answer = await response.json();
  if (response.status === 201) {
    message.textContent = `started ${answer.id}: `;
    message.dataset.run = answer.id;
    const live = element("a", "watch it live");
    live.href = "/#";
    message.append(live);
    $("#plan-confirm").checked = false;
    showPlan(planState.name);
    return;
  }
  message.className = "error";
  message.textContent = `not started (${response.status}): ${typeof answer.detail === "string" ? answer.detail : JSON.stringify(answer.detail)}`;
}
