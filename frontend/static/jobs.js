// One job's page: progress (step, loss, ETA, loss plot) and the log, polled until the job ends.
"use strict";
(function () {
  const box = document.getElementById("job");
  if (!box) return;
  const id = box.dataset.jobId;
  const logEl = document.getElementById("log");
  const canvas = document.getElementById("loss-plot"), ctx = canvas.getContext("2d");
  let offset = 0, done = false;
  const eta = (s) => s === null ? "—" : `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;

  function plot(history) {
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const pts = history.filter((p) => typeof p.loss === "number");
    if (pts.length < 2) return;
    const xs = pts.map((p) => p.step), all = pts.flatMap((p) => [p.loss, p.val_loss]).filter((v) => typeof v === "number");
    const x0 = Math.min(...xs), x1 = Math.max(...xs) || 1, lo = Math.min(...all), hi = Math.max(...all);
    const X = (v) => 30 + ((v - x0) / ((x1 - x0) || 1)) * (canvas.width - 40);
    const Y = (v) => canvas.height - 10 - ((v - lo) / ((hi - lo) || 1)) * (canvas.height - 20);
    [["loss", "#2457c5"], ["val_loss", "#c5412a"]].forEach(([k, c]) => {
      ctx.strokeStyle = c; ctx.beginPath(); let started = false;
      pts.forEach((p) => { if (typeof p[k] !== "number") return; started ? ctx.lineTo(X(p.step), Y(p[k])) : ctx.moveTo(X(p.step), Y(p[k])); started = true; });
      ctx.stroke();
    });
  }

  // An experiment's stages: one row each, built with textContent (never HTML from data).
  function stages(board) {
    const box = document.getElementById("stages-box");
    if (!board.stages.length) return;
    box.hidden = false;
    document.getElementById("stages-backend").textContent = `(${board.backend} backend)`;
    const body = document.querySelector("#stages tbody");
    body.replaceChildren(...board.stages.map((s) => {
      const row = document.createElement("tr");
      row.dataset.stage = s.key;
      const progress = s.step === null ? "—" : (s.total ? `${s.step} / ${s.total}` : `${s.step}`);
      const node = s.node ? (s.node_id ? `${s.node} (${s.node_id})` : s.node) : "—";
      [s.cell, s.kind, s.state, node, s.attempt ? `${s.attempt}` : "—", progress].forEach((text, i) => {
        const cell = document.createElement("td");
        cell.textContent = text;
        if (i === 2) cell.className = "badge status-" + s.state;
        row.appendChild(cell);
      });
      if (s.error) row.title = s.error;
      return row;
    }));
  }

  async function tick() {
    try {
      const job = await api("GET", `/api/jobs/${id}`);
      const status = document.getElementById("job-status");
      status.textContent = job.status; status.className = "badge status-" + job.status;
      document.getElementById("job-reason").textContent = job.reason || "";
      const p = await api("GET", `/api/jobs/${id}/progress`);
      document.getElementById("p-step").textContent = p.step === null ? "—" : (p.total_steps ? `${p.step} / ${p.total_steps}` : p.step);
      document.getElementById("p-loss").textContent = fmt(p.loss, 4);
      document.getElementById("p-val").textContent = fmt(p.val_loss, 4);
      document.getElementById("p-eta").textContent = eta(p.eta_s);
      plot(p.history);
      stages(await api("GET", `/api/jobs/${id}/stages`));
      for (;;) {
        const log = await api("GET", `/api/jobs/${id}/log?offset=${offset}`);
        if (log.text) logEl.textContent += log.text;
        if (log.next_offset === offset) break;
        offset = log.next_offset;
      }
      done = !["queued", "running"].includes(job.status);
    } catch (e) { /* try again */ }
    if (!done) setTimeout(tick, 1000);
    else if (document.getElementById("cancel")) document.getElementById("cancel").disabled = true;
  }
  tick();
})();
