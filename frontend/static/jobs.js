// One job's page: progress (step, loss, ETA, loss plot) and the log, polled until the job ends.
"use strict";
(function () {
  const box = document.getElementById("job");
  if (!box) return;
  const id = box.dataset.jobId;
  const logEl = document.getElementById("log");
  const canvas = document.getElementById("loss-plot"), ctx = canvas ? canvas.getContext("2d") : null;
  const show = (elId, text) => { const el = document.getElementById(elId); if (el) el.textContent = text; };
  let offset = 0, done = false;
  const eta = (s) => s === null ? "—" : `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;

  // Training and validation loss against optimiser steps, with both axes and a legend.
  function plot(history) {
    if (!canvas) return;
    const w = canvas.width, h = canvas.height, left = 56, right = 10, top = 22, bottom = 34;
    ctx.clearRect(0, 0, w, h);
    const pts = history.filter((p) => typeof p.loss === "number" || typeof p.val_loss === "number");
    ctx.font = "11px sans-serif"; ctx.fillStyle = "#66707a";
    if (pts.length < 2) { ctx.fillText("no loss yet", left, top + 20); return; }
    const xs = pts.map((p) => p.step), all = pts.flatMap((p) => [p.loss, p.val_loss]).filter((v) => typeof v === "number");
    const x0 = Math.min(...xs), x1 = Math.max(...xs), lo = Math.min(...all), hi = Math.max(...all);
    const X = (v) => left + ((v - x0) / ((x1 - x0) || 1)) * (w - left - right);
    const Y = (v) => h - bottom - ((v - lo) / ((hi - lo) || 1)) * (h - top - bottom);
    // Axes: a frame, 3 value ticks on y, first/middle/last step on x, and their titles.
    ctx.strokeStyle = "#c9d0d6"; ctx.strokeRect(left, top, w - left - right, h - top - bottom);
    ctx.textAlign = "right";
    [lo, (lo + hi) / 2, hi].forEach((v) => ctx.fillText(v.toPrecision(3), left - 4, Y(v) + 4));
    ctx.textAlign = "center";
    [x0, Math.round((x0 + x1) / 2), x1].forEach((v) => ctx.fillText(`${v}`, X(v), h - bottom + 14));
    ctx.fillText("optimiser step", left + (w - left - right) / 2, h - 4);
    ctx.save(); ctx.translate(12, top + (h - top - bottom) / 2); ctx.rotate(-Math.PI / 2);
    ctx.fillText("loss", 0, 0); ctx.restore();
    ctx.textAlign = "start";
    const series = [["loss", "training loss", "#2457c5"], ["val_loss", "validation loss", "#c5412a"]];
    series.forEach(([k, label, c], i) => {
      ctx.strokeStyle = c; ctx.lineWidth = 1.5; ctx.beginPath(); let started = false;
      pts.forEach((p) => { if (typeof p[k] !== "number") return; started ? ctx.lineTo(X(p.step), Y(p[k])) : ctx.moveTo(X(p.step), Y(p[k])); started = true; });
      ctx.stroke();
      const lx = left + 8 + i * 130;  // legend above the frame
      ctx.fillStyle = c; ctx.fillRect(lx, 8, 14, 3); ctx.fillStyle = "#33404c"; ctx.fillText(label, lx + 18, 13);
    });
  }

  // Cancel asks first, saying how long the job has run and what is kept.
  const cancelForm = document.getElementById("cancel-form");
  if (cancelForm) cancelForm.addEventListener("submit", (event) => {
    const started = Date.parse(cancelForm.dataset.started || "");
    const ran = Number.isFinite(started) ? ` It has run ${eta((Date.now() - started) / 1000)}.` : "";
    const kept = cancelForm.dataset.kind === "train" ? " Training stops; its last checkpoint stays in the job's folder." : "";
    if (!window.confirm(`Cancel job ${id} (${cancelForm.dataset.kind})?${ran}${kept}`)) event.preventDefault();
  });

  // An experiment's stages: one row each, built with textContent (never HTML from data).
  function stages(board) {
    const box = document.getElementById("stages-box");
    if (!board.stages.length) return;
    box.hidden = false;
    document.getElementById("stages-backend").textContent =
      `(${board.backend} backend)` + (board.eta ? ` · ${board.eta}` : "");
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
      show("p-step", p.step === null ? "—" : (p.total_steps ? `${p.step} / ${p.total_steps}` : p.step));
      show("p-loss", fmt(p.loss, 4));
      show("p-val", fmt(p.val_loss, 4));
      show("p-eta", ["queued", "running"].includes(job.status) ? eta(p.eta_s) : "—");
      if (p.rollouts_done !== null) {
        show("p-rollouts", p.rollouts_total ? `${p.rollouts_done} / ${p.rollouts_total}` : `${p.rollouts_done}`);
        show("p-successes", `${p.successes} of ${p.rollouts_done} (${Math.round(100 * p.successes / p.rollouts_done)} %)`);
      }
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
    else {
      // The job has ended: the launch banner is stale, and Cancel can do nothing.
      document.querySelectorAll(".flash:not(.error)").forEach((el) => {
        if (el.textContent.startsWith(`job ${id} `)) el.remove();
      });
      const cancel = document.getElementById("cancel");
      if (cancel) { cancel.disabled = true; cancel.title = "the job has ended"; }
    }
  }
  tick();
})();
