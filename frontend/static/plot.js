// A tiny multi-series time plot on a canvas (no library, no build step).
"use strict";
const PLOT_COLORS = ["#2457c5", "#c5412a", "#1e7d32", "#a15c00", "#7b3fb3", "#00838f", "#5d6b78", "#c2185b"];

class TimePlot {
  constructor(canvas, nSeries, windowS) {
    this.canvas = canvas; this.ctx = canvas.getContext("2d");
    this.n = nSeries; this.windowS = windowS; this.t = []; this.ys = [];
  }
  push(t, values) {
    if (!Array.isArray(values)) return;
    this.t.push(t); this.ys.push(values.slice(0, this.n));
    const cutoff = t - this.windowS;
    while (this.t.length && this.t[0] < cutoff) { this.t.shift(); this.ys.shift(); }
  }
  draw() {
    const { ctx, canvas } = this; const w = canvas.width, h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    if (this.t.length < 2) return;
    let lo = Infinity, hi = -Infinity;
    for (const row of this.ys) for (const v of row) { if (v === null || v === undefined) continue; if (v < lo) lo = v; if (v > hi) hi = v; }
    if (!(hi > lo)) { hi = lo + 1; lo -= 1; }
    const pad = 0.05 * (hi - lo); lo -= pad; hi += pad;
    const t1 = this.t[this.t.length - 1], t0 = t1 - this.windowS;
    const axisH = 16, plotH = h - axisH;
    const x = (t) => ((t - t0) / this.windowS) * (w - 40) + 40;
    const y = (v) => plotH - ((v - lo) / (hi - lo)) * plotH;
    ctx.fillStyle = "#66707a"; ctx.font = "11px sans-serif";
    ctx.fillText(hi.toFixed(1), 2, 11); ctx.fillText(lo.toFixed(1), 2, plotH - 3);
    // Time axis: seconds of loop time, a tick every 1, 2 or 5 s.
    const step = this.windowS <= 5 ? 1 : this.windowS <= 10 ? 2 : 5;
    ctx.strokeStyle = "#d9dee3"; ctx.textAlign = "center";
    for (let t = Math.ceil(t0 / step) * step; t <= t1; t += step) {
      ctx.beginPath(); ctx.moveTo(x(t), plotH); ctx.lineTo(x(t), plotH + 4); ctx.stroke();
      ctx.fillText(`${t.toFixed(0)} s`, x(t), h - 2);
    }
    ctx.textAlign = "start";
    if (lo < 0 && hi > 0) { ctx.strokeStyle = "#d9dee3"; ctx.beginPath(); ctx.moveTo(40, y(0)); ctx.lineTo(w, y(0)); ctx.stroke(); }
    for (let j = 0; j < this.n; j++) {
      ctx.strokeStyle = PLOT_COLORS[j % PLOT_COLORS.length]; ctx.lineWidth = 1.3; ctx.beginPath();
      this.t.forEach((t, i) => { const v = this.ys[i][j]; if (v === undefined || v === null) return; i ? ctx.lineTo(x(t), y(v)) : ctx.moveTo(x(t), y(v)); });
      ctx.stroke();
      ctx.fillStyle = ctx.strokeStyle; ctx.fillText("j" + (j + 1), w - 22 * (this.n - j), 11);
    }
  }
}
