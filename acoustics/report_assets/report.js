"use strict";
(function () {
  var T0 = performance.now();
  var D = JSON.parse(document.getElementById("report-data").textContent);
  var PH = [], TP = T0;
  function phase(name) { var t = performance.now(); PH.push(name + " " + (t - TP).toFixed(0)); TP = t; }
  phase("parse");
  var C = D.columns, N = (C.tau_s || []).length, FS = D.fs;
  var DPR = window.devicePixelRatio || 1;
  var COL = { suspect: "#ff7f0e", faint: "#9467bd", clipped: "#d62728", other: "#17becf",
              plain: "#1f77b4", rejected: "#7f7f7f", clutter: "#b5b5b5" };
  var SUSPECT = {}; D.suspect.forEach(function (f) { SUSPECT[f] = 1; });
  var SEQCOL = ["#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#ff7f0e", "#7f7f7f"];

  function $(id) { return document.getElementById(id); }
  function el(tag, cls, text) {
    var e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function col(name, j) { var c = C[name]; return c ? c[j] : null; }
  function fin(v) { return typeof v === "number" && isFinite(v); }
  function fmt(v, p) { return fin(v) ? Number(v.toPrecision(p || 4)).toString() : "–"; }
  function cls(flags) {
    var s = "plain", k;
    for (k = 0; k < flags.length; k++) { if (SUSPECT[flags[k]]) return "suspect"; }
    if (flags.indexOf("faint") >= 0) return "faint";
    if (flags.indexOf("clipped") >= 0) return "clipped";
    for (k = 0; k < flags.length; k++) { if (flags[k] !== "end") s = "other"; }
    return s;
  }
  var CLS = D.flags.map(cls);

  function decode(b64, scale) {
    var s = atob(b64), n = s.length >> 1, out = new Float32Array(n), i, v;
    for (i = 0; i < n; i++) {
      v = s.charCodeAt(2 * i) | (s.charCodeAt(2 * i + 1) << 8);
      out[i] = (v > 32767 ? v - 65536 : v) * scale;
    }
    return out;
  }

  function ticks(a, b, n) {
    var span = b - a; if (!(span > 0)) return [a];
    var step = Math.pow(10, Math.floor(Math.log10(span / n))), r = span / n / step;
    step *= r > 5 ? 10 : r > 2 ? 5 : r > 1 ? 2 : 1;
    var out = [], t;
    for (t = Math.ceil(a / step) * step; t <= b + 1e-9 * span; t += step) out.push(Math.abs(t) < 1e-12 * span ? 0 : t);
    return out;
  }
  function setup(canvas, cssW, cssH) {
    var w = cssW || canvas.clientWidth || canvas.width, h = cssH || canvas.clientHeight || canvas.height;
    canvas.width = Math.round(w * DPR); canvas.height = Math.round(h * DPR);
    var ctx = canvas.getContext("2d"); ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.clearRect(0, 0, w, h);
    return { ctx: ctx, w: w, h: h };
  }
  // axes with ticks; returns x(), y() data-to-pixel maps and the plot box
  function axes(g, xr, yr, xl, yl, m) {
    m = m || { l: 56, r: 12, t: 10, b: 38 };
    var ctx = g.ctx, L = m.l, R = g.w - m.r, Tp = m.t, B = g.h - m.b;
    var x = function (v) { return L + (v - xr[0]) / (xr[1] - xr[0]) * (R - L); };
    var y = function (v) { return B - (v - yr[0]) / (yr[1] - yr[0]) * (B - Tp); };
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1; ctx.strokeRect(L, Tp, R - L, B - Tp);
    if (m.bare) return { x: x, y: y, L: L, R: R, T: Tp, B: B };
    ctx.fillStyle = "#444"; ctx.font = "11px sans-serif"; ctx.textAlign = "center";
    ticks(xr[0], xr[1], Math.max(2, (R - L) / 90)).forEach(function (t) {
      ctx.fillRect(x(t), B, 1, 4); ctx.fillText(Number(t.toPrecision(6)).toString(), x(t), B + 15);
    });
    ctx.textAlign = "right";
    ticks(yr[0], yr[1], Math.max(2, (B - Tp) / 50)).forEach(function (t) {
      ctx.fillRect(L - 4, y(t), 4, 1); ctx.fillText(Number(t.toPrecision(6)).toString(), L - 6, y(t) + 4);
    });
    ctx.textAlign = "center"; ctx.fillText(xl, (L + R) / 2, g.h - 6);
    ctx.save(); ctx.translate(12, (Tp + B) / 2); ctx.rotate(-Math.PI / 2); ctx.fillText(yl, 0, 0); ctx.restore();
    return { x: x, y: y, L: L, R: R, T: Tp, B: B };
  }
  function clip(ctx, a) { ctx.save(); ctx.beginPath(); ctx.rect(a.L, a.T, a.R - a.L, a.B - a.T); ctx.clip(); }
  function range(vals, pad) {
    var lo = Infinity, hi = -Infinity;
    vals.forEach(function (v) { if (fin(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } });
    if (!isFinite(lo)) return [0, 1];
    if (hi - lo < 1e-12) { lo -= 0.5; hi += 0.5; }
    var p = (hi - lo) * (pad || 0.05); return [lo - p, hi + p];
  }

  // ---------------------------------------------------------------- filters
  var counts = { "(none)": 0 };
  D.flags.forEach(function (f) {
    if (!f.length) counts["(none)"]++;
    f.forEach(function (x) { counts[x] = (counts[x] || 0) + 1; });
  });
  var active = {};
  var fbox = $("filters");
  fbox.appendChild(el("span", "muted", "show impacts flagged:"));
  Object.keys(counts).forEach(function (k) {
    if (!counts[k]) return;
    active[k] = true;
    var lab = el("label"), cb = el("input");
    cb.type = "checkbox"; cb.checked = true; cb.dataset.flag = k;
    cb.addEventListener("change", function () { active[k] = cb.checked; applyFilter(); });
    lab.appendChild(cb); lab.appendChild(document.createTextNode(" " + k + " (" + counts[k] + ")"));
    fbox.appendChild(lab);
  });
  var onlyBtn = el("button", "", "flagged only"); onlyBtn.type = "button";
  onlyBtn.addEventListener("click", function () {
    fbox.querySelectorAll("input").forEach(function (cb) {
      cb.checked = cb.dataset.flag !== "(none)" && cb.dataset.flag !== "end"; active[cb.dataset.flag] = cb.checked;
    });
    applyFilter();
  });
  var allBtn = el("button", "", "all"); allBtn.type = "button";
  allBtn.addEventListener("click", function () {
    fbox.querySelectorAll("input").forEach(function (cb) { cb.checked = true; active[cb.dataset.flag] = true; });
    applyFilter();
  });
  fbox.appendChild(onlyBtn); fbox.appendChild(allBtn);
  function shown(j) {
    var f = D.flags[j];
    if (!f.length) return !!active["(none)"];
    for (var k = 0; k < f.length; k++) if (active[f[k]]) return true;
    return false;
  }

  // ---------------------------------------------------------------- headline, notes, legend
  var S = D.summary || {};
  var head = [N + " impacts in " + (S.n_sequences || 0) + " drops",
    "median ε = " + fmt(S.eps_median, 5) + " (" + (S.n_eps || 0) + " values)",
    (S.n_flagged || 0) + " flagged",
    (D.rejected.length) + " rejected, " + (D.clutter.length) + " clutter",
    fmt(S.duration_s, 5) + " s at " + fmt(FS, 6) + " Hz" + (S.channel !== undefined ? ", channel " + S.channel : ""),
    "method " + (S.method || "?")];
  if (fin(S.elapsed_s)) head.push("analysed in " + fmt(S.elapsed_s, 3) + " s (" + fmt(S.x_real_time, 3) + "× real time)");
  $("headline").textContent = head.join(" · ");
  (S.notes || []).forEach(function (n) { $("notes").appendChild(el("li", "", n)); });
  var LEG = [["plain", "impact (no flag or end)"], ["suspect", "suspect: " + D.suspect.join(", ")], ["faint", "faint"],
    ["clipped", "clipped"], ["other", "other flags"], ["rejected", "rejected detection"], ["clutter", "clutter"]];
  LEG.forEach(function (p) {
    var s = el("span"), sw = el("span", "sw"); sw.style.background = COL[p[0]];
    s.appendChild(sw); s.appendChild(document.createTextNode(p[1])); $("legend").appendChild(s);
  });

  // ---------------------------------------------------------------- overview
  var ov = $("ov"), E = D.env, dur = D.n_frames / FS;
  var levels = [{ mn: decode(E.mn, E.scale), mx: decode(E.mx, E.scale), b: E.bucket }];
  while (levels[levels.length - 1].mn.length > 2000) {
    var p = levels[levels.length - 1], n2 = Math.ceil(p.mn.length / 2), mn = new Float32Array(n2), mx = new Float32Array(n2);
    for (var i = 0; i < n2; i++) {
      var a = 2 * i, b = Math.min(2 * i + 1, p.mn.length - 1);
      mn[i] = Math.min(p.mn[a], p.mn[b]); mx[i] = Math.max(p.mx[a], p.mx[b]);
    }
    levels.push({ mn: mn, mx: mx, b: p.b * 2 });
  }
  phase("envelope");
  var view = [0, dur], ovAx = null, peak = E.scale * 32767;
  var marks = [];
  for (var j = 0; j < N; j++) marks.push({ t: col("tau_s", j), c: COL[CLS[j]], j: j, kind: "impact" });
  D.rejected.forEach(function (t, k) { marks.push({ t: t, c: COL.rejected, j: N + k, kind: "rejected" }); });
  D.clutter.forEach(function (t, k) { marks.push({ t: t, c: COL.clutter, j: N + D.rejected.length + k, kind: "clutter" }); });
  function drawOverview() {
    var g = setup(ov, ov.clientWidth, 240), ctx = g.ctx;
    var gain = +$("ov-gain").value, yr = [-peak / gain, peak / gain];
    var ax = axes(g, view, yr, "time (s)", "signal (full scale)"); ovAx = ax;
    var W = ax.R - ax.L, spp = (view[1] - view[0]) / W;  // seconds per pixel
    var lv = 0;
    while (lv + 1 < levels.length && levels[lv + 1].b / FS <= spp) lv++;
    var Lv = levels[lv], bs = Lv.b / FS;
    clip(ctx, ax);
    ctx.fillStyle = "#555";
    for (var px = 0; px < W; px++) {
      var t0 = view[0] + px * spp, b0 = Math.max(0, Math.floor(t0 / bs)), b1 = Math.min(Lv.mn.length, Math.max(b0 + 1, Math.ceil((t0 + spp) / bs)));
      if (b0 >= Lv.mn.length) break;
      var lo = Infinity, hi = -Infinity;
      for (var b = b0; b < b1; b++) { if (Lv.mn[b] < lo) lo = Lv.mn[b]; if (Lv.mx[b] > hi) hi = Lv.mx[b]; }
      var y1 = ax.y(hi), y2 = ax.y(lo);
      ctx.fillRect(ax.L + px, y1, 1, Math.max(1, y2 - y1));
    }
    marks.forEach(function (m) {
      if (m.t < view[0] || m.t > view[1]) return;
      if (m.kind === "impact" && !shown(m.j)) return;
      var x = Math.round(ax.x(m.t)) + 0.5;
      ctx.strokeStyle = m.c; ctx.globalAlpha = m.kind === "impact" ? 0.85 : 0.7;
      ctx.setLineDash(m.kind === "impact" ? [] : [3, 3]); ctx.lineWidth = m.kind === "impact" ? 1.2 : 1;
      ctx.beginPath();
      if (m.kind === "impact") { ctx.moveTo(x, ax.T); ctx.lineTo(x, ax.T + 14); ctx.moveTo(x, ax.B - 14); ctx.lineTo(x, ax.B); }
      else { ctx.moveTo(x, ax.B - 30); ctx.lineTo(x, ax.B); }
      ctx.stroke();
      if (m.kind === "impact") { ctx.globalAlpha = 0.18; ctx.beginPath(); ctx.moveTo(x, ax.T + 14); ctx.lineTo(x, ax.B - 14); ctx.stroke(); }
    });
    ctx.globalAlpha = 1; ctx.setLineDash([]); ctx.restore();
    $("ov-range").textContent = fmt(view[0], 6) + " – " + fmt(view[1], 6) + " s";
  }
  function zoom(f, tc) {
    var w = view[1] - view[0];
    if (!f) { view = [0, dur]; drawOverview(); return; }
    if (tc === undefined) tc = (view[0] + view[1]) / 2;
    var nw = Math.min(dur, Math.max(w * f, 200 / FS));
    var a = tc - (tc - view[0]) / w * nw;
    a = Math.max(0, Math.min(dur - nw, a)); view = [a, a + nw]; drawOverview();
  }
  function tAt(ev) { var r = ov.getBoundingClientRect(); return view[0] + (ev.clientX - r.left - ovAx.L) / (ovAx.R - ovAx.L) * (view[1] - view[0]); }
  ov.addEventListener("wheel", function (ev) { ev.preventDefault(); zoom(ev.deltaY < 0 ? 0.8 : 1.25, tAt(ev)); }, { passive: false });
  var drag = null;
  ov.addEventListener("mousedown", function (ev) { drag = { x: ev.clientX, v: view.slice(), moved: false }; });
  window.addEventListener("mousemove", function (ev) {
    if (!drag) return;
    var dx = ev.clientX - drag.x; if (Math.abs(dx) > 3) drag.moved = true;
    var w = drag.v[1] - drag.v[0], a = drag.v[0] - dx / (ovAx.R - ovAx.L) * w;
    a = Math.max(0, Math.min(dur - w, a)); view = [a, a + w]; drawOverview();
  });
  window.addEventListener("mouseup", function (ev) {
    if (drag && !drag.moved && ev.target === ov) {
      var t = tAt(ev), best = null, bd = 6 * (view[1] - view[0]) / (ovAx.R - ovAx.L);
      marks.forEach(function (m) { var d = Math.abs(m.t - t); if (d < bd && (m.kind !== "impact" || shown(m.j))) { bd = d; best = m; } });
      if (best) select(best.j, true);
    }
    drag = null;
  });
  document.querySelectorAll("[data-zoom]").forEach(function (b) { b.addEventListener("click", function () { zoom(+b.dataset.zoom); }); });
  $("ov-gain").addEventListener("change", drawOverview);

  // ---------------------------------------------------------------- eps(V), V(t)
  function drawPlots() {
    var V = C.V_mps || [], e = C.eps || [], ee = C.eps_err || [];
    var g = setup($("epsV"), 560, 380), ctx = g.ctx, okE = [], okV = [];
    for (var j = 0; j < N; j++) if (fin(V[j]) && fin(e[j])) { okE.push(e[j]); okV.push(V[j]); }
    if (!okE.length) { ctx.fillStyle = "#777"; ctx.font = "14px sans-serif"; ctx.fillText("no COR measured", 200, 190); }
    else {
      var srt = okE.slice().sort(function (a, b) { return a - b; });
      var q = function (p) { return srt[Math.min(srt.length - 1, Math.floor(p * srt.length))]; };
      var ax = axes(g, range(okV), range([q(0.01), q(0.99)], 0.15), "impact speed V (m/s)", "ε");
      clip(ctx, ax);
      for (j = 0; j < N; j++) {
        if (!(fin(V[j]) && fin(e[j])) || !shown(j)) continue;
        var x = ax.x(V[j]), y = ax.y(e[j]), c = CLS[j];
        if (c === "suspect") {
          ctx.strokeStyle = COL.suspect; ctx.lineWidth = 1.5; ctx.beginPath();
          ctx.moveTo(x - 3, y - 3); ctx.lineTo(x + 3, y + 3); ctx.moveTo(x - 3, y + 3); ctx.lineTo(x + 3, y - 3); ctx.stroke();
        } else {
          ctx.strokeStyle = "rgba(80,80,80,0.5)"; ctx.lineWidth = 1;
          if (fin(ee[j])) { ctx.beginPath(); ctx.moveTo(x, ax.y(e[j] - ee[j])); ctx.lineTo(x, ax.y(e[j] + ee[j])); ctx.stroke(); }
          ctx.fillStyle = c === "plain" ? "#333" : COL[c]; ctx.fillRect(x - 1.5, y - 1.5, 3, 3);
        }
      }
      var Q = D.quantiles;
      if (Q) [["q50", []], ["q05", [5, 4]], ["q95", [5, 4]]].forEach(function (p) {
        ctx.strokeStyle = "#d62728"; ctx.lineWidth = p[0] === "q50" ? 2 : 1.2; ctx.setLineDash(p[1]); ctx.beginPath();
        var pen = false;
        Q.V_mps.forEach(function (v, k) {
          var w = Q[p[0]][k]; if (!fin(w)) { pen = false; return; }
          if (pen) ctx.lineTo(ax.x(v), ax.y(w)); else ctx.moveTo(ax.x(v), ax.y(w)); pen = true;
        });
        ctx.stroke(); ctx.setLineDash([]);
      });
      ctx.restore();
    }
    var g2 = setup($("Vt"), 560, 380), tau = C.tau_s || [], seq = C.sequence || [], tv = [], vv = [];
    for (j = 0; j < N; j++) if (fin(V[j])) { tv.push(tau[j]); vv.push(V[j]); }
    if (!vv.length) { g2.ctx.fillStyle = "#777"; g2.ctx.font = "14px sans-serif"; g2.ctx.fillText("no speeds measured", 200, 190); return; }
    var vr = range(vv); vr[0] = Math.min(0, vr[0]);
    var a2 = axes(g2, range(tv), vr, "time τ (s)", "impact speed V (m/s)"), c2 = g2.ctx, last = null;
    clip(c2, a2);
    for (j = 0; j < N; j++) {
      if (!fin(V[j])) { last = null; continue; }
      var cc = SEQCOL[((seq[j] % SEQCOL.length) + SEQCOL.length) % SEQCOL.length], px = a2.x(tau[j]), py = a2.y(V[j]);
      if (last && last.s === seq[j]) { c2.strokeStyle = cc; c2.lineWidth = 1; c2.beginPath(); c2.moveTo(last.x, last.y); c2.lineTo(px, py); c2.stroke(); }
      c2.fillStyle = CLS[j] === "suspect" ? COL.suspect : cc; c2.fillRect(px - 2, py - 2, 4, 4);
      last = { s: seq[j], x: px, y: py };
    }
    c2.restore();
  }

  // ---------------------------------------------------------------- gallery
  var panels = {}, W = D.windows;
  function panelText(j) {
    if (j < N) {
      var err = col("tau_err_s", j);
      return "#" + (j + 1) + " · drop " + col("sequence", j) + " · i " + col("i", j) + " · τ = " +
        (fin(col("tau_s", j)) ? col("tau_s", j).toFixed(6) : "–") + " s ± " + (fin(err) ? fmt(err * 1e6, 3) : "–") + " µs";
    }
    var kind = j < N + D.rejected.length ? "rejected" : "clutter";
    return kind + " · τ = " + W[j].t.toFixed(6) + " s";
  }
  function makePanel(j, box) {
    var p = el("div", "panel"), c = el("div", "pc");  // the canvas is made when first drawn
    var kind = j < N ? CLS[j] : (j < N + D.rejected.length ? "rejected" : "clutter");
    p.id = "panel-" + j; p.dataset.i = j; p.style.borderLeftColor = COL[kind];
    p.classList.add(j < N ? "impact" : "other");
    var h = el("div", "ph", panelText(j)); h.title = "show in the waveform";
    h.addEventListener("click", function () { var t = W[j].t, w = Math.min(dur, 0.05); view = [Math.max(0, t - w / 2), Math.max(0, t - w / 2) + w]; drawOverview(); $("overview").scrollIntoView(); });
    p.appendChild(h); p.appendChild(c);
    var f = el("div", "pf");
    if (j < N) f.appendChild(el("span", "", "SNR " + fmt(col("snr_dB", j), 3) + " dB · V " + fmt(col("V_mps", j), 3) +
      " m/s · ε " + fmt(col("eps", j), 4) + " "));
    (j < N ? D.flags[j] : [kind]).forEach(function (x) { var s = el("span", "flag", x); f.appendChild(s); });
    p.appendChild(f); box.appendChild(p); panels[j] = { el: p, canvas: c, drawn: false };
    return p;
  }
  var PW = 0;  // all panels have the width of the grid column: measured once (one layout)
  function panelWidth() {
    if (!PW) { var q = document.querySelector(".panel:not(.hidden) .pc, .panel:not(.hidden) canvas"); PW = (q && q.clientWidth) || 280; }
    return PW;
  }
  function drawPanel(j) {
    var P = panels[j];
    if (!P.drawn) { var cv = el("canvas"); P.canvas.replaceWith(cv); P.canvas = cv; P.drawn = true; }
    var w = W[j], g = setup(P.canvas, panelWidth(), 120), ctx = g.ctx;
    var raw = decode(w.raw, w.sr), hp = decode(w.hp, w.sh), n = raw.length, m = 0, i;
    for (i = 0; i < n; i++) m += raw[i]; m /= n;
    var gain = +$("g-gain").value, amp = 0;
    for (i = 0; i < n; i++) amp = Math.max(amp, Math.abs(hp[i]), Math.abs(raw[i] - m));
    amp = (amp || 1) / gain;
    var ms = function (k) { return ((w.s + k) / FS - w.t) * 1e3; };
    var ax = axes(g, [-D.half / FS * 1e3, D.half / FS * 1e3], [-amp, amp], "", "", { l: 4, r: 4, t: 4, b: 14, bare: true });
    ctx.fillStyle = "#666"; ctx.font = "10px sans-serif"; ctx.textAlign = "left";
    ctx.fillText("±" + fmt(amp, 2) + " FS", ax.L + 3, ax.T + 11);
    clip(ctx, ax);
    if (j < N) {
      var err = col("tau_err_s", j) * 1e3, half = Math.max(1, Math.abs(ax.x(err) - ax.x(0)));
      if (fin(err)) { ctx.fillStyle = "rgba(214,39,40,0.18)"; ctx.fillRect(ax.x(0) - half, ax.T, 2 * half, ax.B - ax.T); }
      var a = col("amplitude", j), snr = col("snr_dB", j);
      if (fin(a) && fin(snr)) {
        var bg = a / Math.pow(10, snr / 20);
        ctx.strokeStyle = "#1f77b4"; ctx.setLineDash([4, 3]); ctx.lineWidth = 1; ctx.beginPath();
        ctx.moveTo(ax.L, ax.y(bg)); ctx.lineTo(ax.R, ax.y(bg)); ctx.moveTo(ax.L, ax.y(-bg)); ctx.lineTo(ax.R, ax.y(-bg)); ctx.stroke(); ctx.setLineDash([]);
      }
    }
    function trace(x, off, color, lw) {
      ctx.strokeStyle = color; ctx.lineWidth = lw; ctx.beginPath();
      for (var k = 0; k < n; k++) { var px = ax.x(ms(k)), py = ax.y(x[k] - off); if (k) ctx.lineTo(px, py); else ctx.moveTo(px, py); }
      ctx.stroke();
    }
    if ($("g-raw").checked) trace(raw, m, "#aaa", 1);
    if ($("g-hp").checked) trace(hp, 0, "#111", 1);
    ctx.strokeStyle = "#d62728"; ctx.lineWidth = 1.2; ctx.beginPath(); ctx.moveTo(ax.x(0), ax.T); ctx.lineTo(ax.x(0), ax.B); ctx.stroke();
    ctx.restore();
    ctx.fillStyle = "#666"; ctx.textAlign = "center"; ctx.font = "10px sans-serif";
    [-2, -1, 0, 1, 2].forEach(function (t) { ctx.fillText(t + (t === 2 ? " ms" : ""), Math.min(g.w - 14, ax.x(t)), g.h - 3); });
  }
  var io = "IntersectionObserver" in window ? new IntersectionObserver(function (es) {
    es.forEach(function (e) { if (e.isIntersecting) { var j = +e.target.dataset.i; if (!panels[j].drawn) drawPanel(j); } });
  }, { rootMargin: "300px" }) : null;
  var drawAll = location.hash === "#drawall" || !io;
  var hv = /^#t=([0-9.eE+-]+),([0-9.eE+-]+)$/.exec(location.hash);  // #t=A,B: overview from A to B s
  if (hv && +hv[2] > +hv[1]) view = [Math.max(0, +hv[1]), Math.min(dur, +hv[2])];
  D.order.forEach(function (j) { makePanel(j, $("panels")); });
  for (var k = N; k < W.length; k++) makePanel(k, $("other-panels"));
  if (W.length === N) $("other-panels").appendChild(el("p", "muted", "none"));
  Object.keys(panels).forEach(function (j) { if (drawAll) drawPanel(+j); else io.observe(panels[j].el); });
  function redrawPanels() { Object.keys(panels).forEach(function (j) { if (panels[j].drawn) drawPanel(+j); }); }
  ["g-gain", "g-raw", "g-hp"].forEach(function (id) { $(id).addEventListener("change", redrawPanels); });
  function select(j, scroll) {
    document.querySelectorAll(".panel.sel").forEach(function (p) { p.classList.remove("sel"); });
    var P = panels[j]; if (!P) return;
    P.el.classList.add("sel"); if (scroll) P.el.scrollIntoView({ block: "center" });
  }

  phase("panels");
  // ---------------------------------------------------------------- table
  var names = Object.keys(C), tab = $("table");
  function cell(name, v) {
    if (v === null || v === undefined) return "";
    if (typeof v !== "number") return String(v).replace(/&/g, "&amp;").replace(/</g, "&lt;");
    if (name === "tau_s") return v.toFixed(6);
    if (/_err_s$/.test(name)) return v.toExponential(2);
    if (Number.isInteger(v)) return String(v);
    return v !== 0 && Math.abs(v) < 1e-3 ? v.toExponential(3) : Number(v.toPrecision(6)).toString();
  }
  var html = ["<thead><tr><th data-c=\"#\">#</th>"];
  names.forEach(function (n) { html.push("<th data-c=\"" + n + "\">" + n + "</th>"); });
  html.push("</tr></thead><tbody>");
  for (j = 0; j < N; j++) {
    html.push("<tr data-i=\"" + j + "\"><td>" + (j + 1) + "</td>");
    names.forEach(function (n) { html.push("<td>" + cell(n, C[n][j]) + "</td>"); });
    html.push("</tr>");
  }
  tab.innerHTML = html.join("") + "</tbody>";
  var rows = Array.prototype.slice.call(tab.tBodies[0].rows), sortState = { c: "#", dir: 1 };
  tab.tHead.addEventListener("click", function (ev) {
    var c = ev.target.dataset && ev.target.dataset.c; if (!c) return;
    sortState.dir = sortState.c === c ? -sortState.dir : 1; sortState.c = c;
    var key = function (r) { var j = +r.dataset.i; return c === "#" ? j : C[c][j]; };
    rows.sort(function (a, b) {
      var x = key(a), y = key(b);
      if (x === null || x === "") return 1; if (y === null || y === "") return -1;
      return (x < y ? -1 : x > y ? 1 : 0) * sortState.dir;
    });
    var body = tab.tBodies[0]; rows.forEach(function (r) { body.appendChild(r); });
  });
  tab.tBodies[0].addEventListener("click", function (ev) { var r = ev.target.closest("tr"); if (r) select(+r.dataset.i, true); });

  phase("table");
  // ---------------------------------------------------------------- summary
  function kv(obj) {
    var dl = el("dl", "kv");
    Object.keys(obj).forEach(function (k) {
      var v = obj[k], dd = el("dd");
      if (v && typeof v === "object" && !Array.isArray(v)) dd.appendChild(kv(v));
      else if (Array.isArray(v)) dd.textContent = v.length > 12 ? v.length + " values: " + v.slice(0, 12).map(function (x) { return typeof x === "number" ? fmt(x, 7) : x; }).join(", ") + ", …" : (v.length ? v.map(function (x) { return typeof x === "number" ? fmt(x, 7) : x; }).join(", ") : "none");
      else dd.textContent = typeof v === "number" ? fmt(v, 7) : String(v);
      dl.appendChild(el("dt", "", k)); dl.appendChild(dd);
    });
    return dl;
  }
  $("summary-body").appendChild(kv(S));

  function applyFilter() {
    var n = 0;
    for (var j = 0; j < N; j++) { var s = shown(j); panels[j].el.classList.toggle("hidden", !s); if (s) n++; }
    rows.forEach(function (r) { r.classList.toggle("hidden", !shown(+r.dataset.i)); });
    $("g-count").textContent = n + " of " + N + " impacts shown";
    drawOverview(); drawPlots();
  }
  window.addEventListener("resize", function () { PW = 0; drawOverview(); redrawPanels(); });
  applyFilter();
  phase("draw");
  var ms = performance.now() - T0, done = el("div", "", "");
  done.id = "report-done"; done.hidden = true;
  done.dataset.ms = ms.toFixed(1); done.dataset.nav = performance.now().toFixed(1); done.dataset.panels = document.querySelectorAll(".panel.impact").length;
  done.dataset.errors = window.__errors.length; done.dataset.phases = PH.join(", ");
  document.body.appendChild(done);
  window.addEventListener("load", function () { done.dataset.load = performance.now().toFixed(1); });
  $("status").textContent = "page drawn in " + ms.toFixed(0) + " ms (" + (drawAll ? "all panels" : "visible panels; the others as you scroll") + ")";
})();
