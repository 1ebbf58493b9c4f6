// rig-daq dashboard: the server (the token on every call, the fetch stream), the session, formatting and the time axis.
// The page is plain JavaScript in ES modules along its sections (core, chart, live, runs, compare, main), no build
// step. Every data call sends the token in the Authorization header; the live stream is a fetch stream for the
// same reason (EventSource cannot send a header).
import { showLogin } from "./main.js";

export const TOKEN_KEY = "rig-daq-token";
export const HISTORY_POINTS = 3000;    // a late joiner's first view of the run: rows a series
export const MAX_ROWS = 8000;          // beyond this the plot keeps every other row: memory and frame time stay flat
export const SERIES = ["shoe_c", "beam_c", "bolt_c", "rim_c", "tyre_avg_c", "tyre_max_c", "braking_power_w"];   // every recorded channel
export const READINGS = ["speed_kmh", "axle_force_n", "driving_power_w", "braking_power_w", "shoe_c", "beam_c",
  "tyre_avg_c", "tyre_max_c", "rim_c"];
export const MARKED = new Set(["fault", "limit", "operator", "gap", "drill"]);

export const $ = (selector) => document.querySelector(selector);
export const stats = window.rigStats = { firstDraw: null, frames: 0, frameMs: [], rows: 0, maxRows: MAX_ROWS,   // bench/dashboard.py
  resizeListeners: 0,   // window listeners the plots hold (one per plot on the page, tests)
  runsShown: 0,         // Runs lists drawn: a test waits for the next, not for a row of the last one
  planPollsHeld: 0 };   // a plan's refreshes left undrawn while an operator typed into its matrix (tests)
export const resizers = new Map();   // plot container → its window resize listener: a new plot there replaces the old one's
export const session = { token: sessionStorage.getItem(TOKEN_KEY), protocol: null };   // who, and GET /protocol
window.rigSession = session;   // the tests change the token under the page, as a new service token would
// a column's unit from the run folder's schema (GET /protocol: units), e.g. unit("shoe_c") → "°C"
export const unit = (column) => (session.protocol && session.protocol.units && session.protocol.units[column]) || "";
// and its name on plots and pages (GET /protocol: labels), e.g. label("tyre_avg_c") → "tyre avg (L1)"
export const label = (column) => (session.protocol && session.protocol.labels && session.protocol.labels[column]) || column;

export class AuthError extends Error {}

// a run no wheel was tested in (the simulator's, or synthesised): never to be mistaken for a test on the rig
export const SIMULATED = "SIMULATED — not a test of a wheel";
export const isSimulated = (source) => source === "simulated" || source === "synthetic";
export function simulatedBadge() { return element("span", SIMULATED, "simulated"); }

// -- the server -------------------------------------------------------------------------------
export async function api(path, options = {}) {
  const headers = { ...(options.headers || {}), Authorization: `Bearer ${session.token}` };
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

export async function apiJson(path, options) {
  const response = await api(path, options);
  const body = await response.json();
  if (!response.ok) throw new Error(body.detail || response.statusText);
  return body;
}

// Server-sent events read from a fetch stream: "event: kind" / "data: json" blocks split on a blank line.
export async function readStream(path, onEvent, signal) {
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
export const fmt = (v, digits = 1) => (v === null || v === undefined || Number.isNaN(v) ? "—" : Number(v).toFixed(digits));
export const hours = (s) => `${(s / 3600).toFixed(2)} h`;
// h:mm, as a technician reads a test's time (−0:12 before brake-on on a compare plot)
export function hmm(s) {
  const m = Math.round(Math.abs(s) / 60);
  return `${s < 0 && m ? "−" : ""}${Math.floor(m / 60)}:${String(m % 60).padStart(2, "0")}`;
}
// ticks on round minutes, whole hours (GET /protocol: time_steps_s, rig_daq.timeaxis's); beyond 2 h a tick
// on every whole hour (or every 2nd, 4th); shorter runs on round minutes
export const timeSteps = (u, axis, min, max) => {
  const steps = session.protocol.time_steps_s;
  return max - min > 7200 ? steps.filter((s) => s >= 3600) : steps;
};
export const timeAxis = (label) => ({ label, incrs: timeSteps, space: 60, values: (u, v) => {
  const labels = v.map(hmm);
  if (u.root.parentElement) u.root.parentElement.dataset.ticks = labels.join(" ");   // what the axis shows (tests)
  return labels;
} });
export function clock(s) {
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = Math.floor(s % 60);
  return `${h}:${String(m).padStart(2, "0")}:${String(sec).padStart(2, "0")}`;
}
export function estimateWords(p) {
  if (!p) return "";
  const what = p.limit === null ? "no limit before the end of braking"
    : `the ${p.limit} limit (${p.limit_c} °C) in about ${hours(p.limit_in_s)} of test time`;
  return `Model estimate (not a safety function): ${what}.`;
}
export function element(tag, text, className) {
  const e = document.createElement(tag);
  if (text !== undefined) e.textContent = text;
  if (className) e.className = className;
  return e;
}
