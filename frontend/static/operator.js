// Operator page: live plots from /ws/telemetry, rig commands, episodes with replay.
"use strict";
(function () {
  const windowSel = document.getElementById("window-s");
  const tauPlot = new TimePlot(document.getElementById("plot-tau"), 7, parseFloat(windowSel.value));
  const curPlot = new TimePlot(document.getElementById("plot-current"), 8, parseFloat(windowSel.value));
  windowSel.addEventListener("change", () => { tauPlot.windowS = curPlot.windowS = parseFloat(windowSel.value); fresh = true; });
  const wsState = document.getElementById("ws-state");
  const result = document.getElementById("cmd-result");
  const kf = document.getElementById("kf"), kfValue = document.getElementById("kf-value");
  const controller = document.getElementById("controller");
  const kfUnlock = document.getElementById("kf-unlock");
  const kfNumber = document.getElementById("kf-number"), kfWarning = document.getElementById("kf-warning");
  let last = null, limits = null, fresh = false;

  function connect() {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const ws = new WebSocket(`${proto}://${location.host}/ws/telemetry?rate_hz=30`);
    ws.onopen = () => { wsState.textContent = "telemetry: live"; };
    ws.onmessage = (ev) => {
      const s = JSON.parse(ev.data); last = s; fresh = true;
      tauPlot.push(s.t_s, s.tau_ext); curPlot.push(s.t_s, s.leader_goal_current_ma);
      wsState.textContent = `telemetry: live (tick ${s.tick}, dropped ${s.dropped})`;
    };
    ws.onclose = () => { wsState.textContent = "telemetry: disconnected, retrying…"; setTimeout(connect, 1000); };
  }
  connect();
  // Redraw only when a sample came in (30 a second), not on every display frame: on a
  // 2-core machine the page's drawing competes with the control loop for the CPU.
  function frame() {
    if (fresh) { tauPlot.draw(); curPlot.draw(); fresh = false; }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);

  async function refreshHealth() {
    try {
      const h = await api("GET", "/api/control/health");
      // What the operator must know first: whether the arm follows GELLO right now.
      const shown = rigBadge(h);
      document.getElementById("rig-state").textContent = shown;
      document.getElementById("rig-state").className = "badge state-" + shown;
      document.getElementById("rig-desc").textContent = h.description;
      const s = h.status;
      const fault = document.getElementById("rig-fault");
      fault.hidden = !(s && s.fault); fault.textContent = s && s.fault ? s.fault : "";
      // Recover exists only for a follower that reports faults (a real FR3), and only
      // means something while it is faulted.
      document.getElementById("recover-row").hidden = !(s && s.can_recover && s.fault);
      // Also when the badge says something more urgent (slow loop, degraded).
      document.getElementById("engaged").textContent = s ? String(s.engaged) : "—";
      document.getElementById("rate").textContent = s ? fmt(s.measured_rate_hz, 1) + " Hz" : "—";
      document.getElementById("overruns").textContent = s ? s.overruns : "—";
      document.getElementById("bus-errors").textContent = s ? s.bus_errors : "—";
      document.getElementById("recording").textContent = s ? String(s.recording) : "—";
      if (s) {
        // The control process refuses k_f beyond k_f_max; k_f_safe_max is its stable range.
        limits = { max: s.k_f_max, safe: s.k_f_safe_max ?? s.k_f_max, guard: s.passivity_guard };
        // The slider stops at the stable maximum unless the operator unlocks the rest:
        // one click on it must never apply five times the stable gain.
        kf.max = kfUnlock.checked ? s.k_f_max : limits.safe;
        if (document.activeElement !== kfNumber) kfNumber.value = s.k_f;
        document.getElementById("kf-range").textContent =
          `0 – ${fmt(s.k_f_max, 3)} (stable up to ${fmt(s.k_f_safe_max ?? s.k_f_max, 3)})`;
        if (document.activeElement !== kf) { kf.value = s.k_f; kfValue.textContent = fmt(s.k_f, 3); }
        if (document.activeElement !== controller) controller.value = s.controller;
      }
    } catch (e) { /* next poll */ }
  }
  refreshHealth(); setInterval(refreshHealth, 1000);

  // ``label``: what the result line calls the command (default: its path), so a query
  // string never reaches the page URL-encoded.
  async function run(cmd, body, label) {
    const what = label || cmd;
    try {
      const r = await api("POST", "/api/control/" + cmd, body);
      result.textContent = `${what}: ok ${r.reply && r.reply.path ? r.reply.path : ""}`;
      if (cmd.startsWith("episode/")) loadEpisodes();
      if (cmd.startsWith("episodes/replay")) refreshReplay();
      return r;
    } catch (e) { result.textContent = `${what}: ${e.message}`; }
    finally { refreshHealth(); }
  }

  // The replay in the 3D view: its progress, a Stop, and no Record or second replay meanwhile.
  const replayBox = document.getElementById("replay-box");
  let replayTimer = null;
  async function refreshReplay() {
    let r = { playing: false };
    try { r = (await api("GET", "/api/control/episodes/replay")).reply; } catch (e) { /* next poll */ }
    if (replayBox) {
      replayBox.hidden = !r.playing;
      if (r.playing) {
        document.getElementById("replay-name").textContent = r.name;
        const bar = document.getElementById("replay-progress");
        bar.max = r.duration_s || 1; bar.value = r.t_s;
        document.getElementById("replay-time").textContent =
          `${r.t_s.toFixed(1)} / ${r.duration_s.toFixed(1)} s (step ${r.step} of ${r.steps}` +
          (r.speed !== 1 ? `, ${r.speed}×)` : ")");
      }
    }
    document.querySelectorAll(".replay-button, [data-cmd='episode/start']").forEach((b) => {
      b.disabled = !!r.playing; b.title = r.playing ? "a replay is playing: stop it first" : "";
    });
    clearTimeout(replayTimer);
    if (r.playing) replayTimer = setTimeout(refreshReplay, 250);
  }
  const replayStop = document.getElementById("replay-stop");
  if (replayStop) replayStop.addEventListener("click", () => run("episodes/replay/stop", undefined, "stop replay"));
  document.querySelectorAll("[data-cmd]").forEach((b) => b.addEventListener("click", () =>
    run(b.dataset.cmd, b.dataset.body ? JSON.parse(b.dataset.body) : (b.dataset.cmd.startsWith("episode/") ? {} : undefined))));
  const recoverButton = document.getElementById("recover");
  recoverButton.addEventListener("click", () => {
    if (window.confirm(recoverButton.dataset.confirm)) run("recover");
  });
  controller.addEventListener("change", () => run("controller", { controller: controller.value }));
  kf.addEventListener("input", () => { kfValue.textContent = fmt(parseFloat(kf.value), 3); });
  // Never clamp silently: a value outside the rig's range is refused here with the range,
  // and one above the stable maximum is sent with a warning.
  function setKf(value) {
    kfWarning.hidden = true;
    if (!Number.isFinite(value)) return;
    if (limits && (value < 0 || value > limits.max)) {
      kfWarning.textContent = `k_f ${value} is outside the range the rig allows (0 – ${fmt(limits.max, 3)}): not applied`;
      kfWarning.hidden = false;
      return;
    }
    if (limits && value > limits.safe) {
      if (!kfUnlock.checked) {
        kfWarning.textContent = `k_f ${value} is above the stable maximum ${fmt(limits.safe, 3)}: ` +
          "tick \u201callow k_f above the stable maximum\u201d to apply it; not applied";
        kfWarning.hidden = false;
        return;
      }
      kfWarning.textContent = `k_f ${value} is above the stable maximum ${fmt(limits.safe, 3)}` +
        (limits.guard ? ": the passivity guard keeps it stable" : "");
      kfWarning.hidden = false;
    }
    run("kf", { k_f: value });
  }
  kf.addEventListener("change", () => setKf(parseFloat(kf.value)));
  kfUnlock.addEventListener("change", () => {
    if (limits) kf.max = kfUnlock.checked ? limits.max : limits.safe;
  });
  kfNumber.addEventListener("change", () => setKf(parseFloat(kfNumber.value)));

  async function loadEpisodes() {
    const tbody = document.querySelector("#episodes tbody");
    try {
      const eps = await api("GET", "/api/control/episodes");
      tbody.replaceChildren(...eps.map((e) => {
        const tr = document.createElement("tr");
        const name = document.createElement("td"); name.textContent = e.name;
        const size = document.createElement("td"); size.textContent = (e.bytes / 1024).toFixed(0) + " KiB";
        const act = document.createElement("td"); const b = document.createElement("button");
        b.className = "secondary replay-button"; b.textContent = "Replay";
        b.onclick = () => {
          const speed = document.getElementById("replay-speed").value;
          run(`episodes/replay?name=${encodeURIComponent(e.name)}&speed=${speed}`, undefined, `replay ${e.name}`);
        };
        act.appendChild(b); tr.append(name, size, act); return tr;
      }));
      if (!eps.length) tbody.innerHTML = '<tr><td colspan="3" class="muted">No episodes yet.</td></tr>';
    } catch (e) { tbody.innerHTML = `<tr><td colspan="3">${e.message}</td></tr>`; }
  }
  loadEpisodes().then(refreshReplay);
})();
