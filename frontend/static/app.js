// Shared page helpers: JSON calls that carry the CSRF token, and the rig health panel.
"use strict";
const CSRF = document.querySelector('meta[name="csrf-token"]')?.content || "";

async function api(method, url, body) {
  const opts = { method, headers: { "X-CSRF-Token": CSRF, "Accept": "application/json" }, credentials: "same-origin" };
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  const resp = await fetch(url, opts);
  let data = null;
  try { data = await resp.json(); } catch (e) { data = null; }
  if (!resp.ok) {
    const detail = data && data.detail ? (typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail)) : resp.statusText;
    throw new Error(detail);
  }
  return data;
}

function fmt(v, digits) { return (v === null || v === undefined) ? "—" : (typeof v === "number" ? v.toFixed(digits) : String(v)); }

// The rig's badge: "engaged" (the arm follows GELLO) or "e-stop" over the process state,
// and "degraded" when health lists a problem, so a green badge never hides one.
function rigBadge(h) {
  const s = h.status;
  if (h.state === "ready" && s && s.estop) return "e-stop";
  if (h.state === "ready" && h.slow_loop) return "slow loop";
  if (h.state === "ready" && h.degraded && h.degraded.length) return "degraded";
  if (h.state === "ready" && s && s.engaged) return "engaged";
  return h.state;
}

function updateHealth(panel, h) {
  const set = (name, text) => { const el = panel.querySelector(`[data-field="${name}"]`); if (el) el.textContent = text; };
  const badge = panel.querySelector('[data-field="state"]');
  if (badge) { const shown = rigBadge(h); badge.textContent = shown; badge.className = "badge state-" + shown.replace(/ /g, "-"); badge.title = h.slow_loop || ""; }
  set("description", h.description);
  const s = h.status;
  set("engaged", s ? String(s.engaged) : "—");
  set("rate", s ? fmt(s.measured_rate_hz, 1) + " Hz" : "—");
  set("overruns", s ? String(s.overruns) : "—");
  set("bus_errors", s ? String(s.bus_errors) : "—");
  set("restarts", String(h.restarts));
  set("last_error", h.last_error || "");
}

function pollHealth() {
  const panel = document.querySelector("[data-poll]");
  if (!panel) return;
  const tick = async () => {
    try { updateHealth(panel, await api("GET", panel.dataset.poll)); } catch (e) { /* shown on next success */ }
  };
  tick();
  setInterval(tick, 1000);
}
document.addEventListener("DOMContentLoaded", pollHealth);

// Forms that change what cannot be changed back ask first (data-confirm holds the question).
document.querySelectorAll("form[data-confirm]").forEach((form) => form.addEventListener("submit", (event) => {
  if (!window.confirm(form.dataset.confirm)) event.preventDefault();
}));
