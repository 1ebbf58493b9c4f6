// rig-daq dashboard: signing in, and the routes between the views.
import { $, apiJson, AuthError, session, stats, TOKEN_KEY } from "./core.js";
import { abortRun, askExpected, fillForm, live, pollRig, start } from "./live.js";
import { exportRun, filtersFromAddress, filtersToAddress, RUNS_PAGE, runsState, showRun, showRuns } from "./runs.js";
import { showCompare } from "./compare.js";
import { planState, showPlan, showPlans, startNext, typingInMatrix } from "./plans.js";

// -- log in and routes --------------------------------------------------------------------------
export function showLogin(message) {
  session.token = null;
  sessionStorage.removeItem(TOKEN_KEY);
  if (live.controller) live.controller.abort();
  live.runId = null;
  for (const id of VIEWS) $(id).hidden = true;
  $("#logout").hidden = true;
  $("#login").hidden = false;
  $("#login-message").textContent = message || "";
}

export async function logIn(candidate) {
  session.token = candidate;
  try {
    session.protocol = await apiJson("/protocol");
  } catch (err) {
    if (!(err instanceof AuthError)) showLogin(`The service does not answer: ${err.message}`);
    return false;
  }
  sessionStorage.setItem(TOKEN_KEY, session.token);
  $("#login").hidden = true;
  $("#logout").hidden = false;
  fillForm();
  try {   // what this user may do: a viewer sees no start form, but may abort (a safe stop is everyone's)
    const me = await apiJson("/whoami");
    $("#whoami").textContent = `${me.name} (${me.role})`;
    session.mayStart = me.may_start;
    $("#start-form").hidden = $("#start-title").hidden = !me.may_start;
    $("#viewer-note").hidden = me.may_start;
  } catch (err) {
    if (err instanceof AuthError) return false;
  }
  return true;
}

// a link with the token (#token=…): kept for the session and taken out of the address bar; true if there was one
export function takeToken() {
  const fragment = location.hash.match(/^#token=(.+)$/);
  if (!fragment) return false;
  session.token = decodeURIComponent(fragment[1]);
  history.replaceState(null, "", location.pathname + location.search);   // a compare link keeps its runs
  return true;
}

export const VIEWS = ["#live-view", "#runs-view", "#run-view", "#compare-view", "#plans-view", "#plan-view"];
export const compareIds = () => new URLSearchParams(location.search).get("compare");

export async function route() {
  if (takeToken()) {   // the link opened in a tab already on another page: log in with it, then its view
    if (!(await logIn(session.token))) return;
  }
  if (!session.token) return;
  const hash = location.hash, runMatch = hash.match(/^#run=(.+)$/), planMatch = hash.match(/^#plan=(.+)$/);
  const view = /^#runs(\?.*)?$/.test(hash) ? "#runs-view" : runMatch ? "#run-view" : hash === "#plans" ? "#plans-view"
    : planMatch ? "#plan-view" : compareIds() ? "#compare-view" : "#live-view";
  for (const id of VIEWS) $(id).hidden = id !== view;
  try {
    if (view === "#runs-view") { filtersFromAddress(); await showRuns(); }
    else if (view === "#run-view") await showRun(decodeURIComponent(runMatch[1]));
    else if (view === "#compare-view") await showCompare(compareIds());
    else if (view === "#plans-view") await showPlans();
    else if (view === "#plan-view") await showPlan(decodeURIComponent(planMatch[1]));
    else await pollRig();
  } catch (err) {
    if (!(err instanceof AuthError)) $("#connection").textContent = err.message;
  }
}

export async function main() {
  takeToken();
  $("#login-form").addEventListener("submit", async (e) => {
    e.preventDefault();
    if (await logIn($("#token").value.trim())) route();
  });
  $("#logout").addEventListener("click", () => showLogin("Logged out."));
  $("#start-form").addEventListener("submit", start);
  for (const name of ["wheel", "braking_power_w", "braking_h"]) $("#start-form")[name].addEventListener("input", askExpected);
  $("#abort").addEventListener("click", abortRun);
  $("#runs-filter").addEventListener("submit", (e) => { e.preventDefault(); runsState.offset = 0; filtersToAddress(); showRuns(); });
  $("#runs-prev").addEventListener("click", () => { runsState.offset = Math.max(0, runsState.offset - RUNS_PAGE); showRuns(); });
  $("#runs-next").addEventListener("click", () => { runsState.offset += RUNS_PAGE; showRuns(); });
  $("#compare-selected").addEventListener("click", () => {
    location.href = `/?compare=${encodeURIComponent([...runsState.selected].join(","))}`;
  });
  for (const button of document.querySelectorAll("#run-exports button")) {
    button.addEventListener("click", () => exportRun($("#run-exports").dataset.run, button.dataset.export));
  }
  $("#plan-start").addEventListener("submit", startNext);
  $("#plan-confirm").addEventListener("change", () => {
    $("#plan-start-button").disabled = !$("#plan-confirm").checked;
  });
  window.addEventListener("hashchange", route);
  // a plan's cells change as its tests run and end: the page follows them
  setInterval(() => {   // not while an operator types a reason into the matrix (plans.js)
    if (!session.token || $("#plan-view").hidden) return;
    if (typingInMatrix()) stats.planPollsHeld += 1;
    else showPlan(planState.name, { poll: true }).catch(() => {});
  }, 3000);
  setInterval(() => { if (session.token && !$("#live-view").hidden) pollRig(); }, 1000);
  if (!session.token) { showLogin(); return; }
  if (await logIn(session.token)) route();
}

main();
