// drill_twin live dashboard: reads /events (Server-Sent Events from `drill-twin view`) and
// draws the last 60 s on canvases. No library, no network access beyond this server.
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const css = getComputedStyle(document.documentElement);
  const color = (v) => css.getPropertyValue(v).trim();
  const C = { bit: color("--bit"), top: color("--top"), set: color("--set"), tob: color("--tob"), wob: color("--wob"),
              sev: color("--sev"), severe: color("--severe"), line: color("--line"), dim: color("--dim"),
              est: color("--est") };
  const RPM = 60 / (2 * Math.PI);
  const params = new URLSearchParams(location.search);
  // what the page shows, for tests and scripts (a hidden element: changing it costs no layout)
  const probe = $("probe");
  let ns = params.get("ns");
  // rows: t [s], bit [rpm], top [rpm], tob [N m], wob [N]; sev: t, sss
  // estimate (the estimator's, optional): t [s], bit, lo, hi (mean -+ 2 std) [rpm], sev [-]
  let R = { t: [], bit: [], top: [], tob: [], wob: [] }, S = { t: [], v: [] }, E = { t: [], bit: [], lo: [], hi: [], sev: [] };
  let epoch = -1, last = null, windowS = 60, severe = 0.8, updates = 0,
    totals = { speed: 0, tob: 0, wob: 0, sev: 0, est: 0 };
  let drawPending = false, lastDraw = 0, tilesPending = false, chartsPending = true;

  function clear() { R = { t: [], bit: [], top: [], tob: [], wob: [] }; S = { t: [], v: [] }; E = { t: [], bit: [], lo: [], hi: [], sev: [] }; }

  function trim(tEnd) {
    const lo = tEnd - windowS;
    let i = 0; while (i < R.t.length && R.t[i] < lo) i++;
    if (i) for (const k in R) R[k].splice(0, i);
    let j = 0; while (j < S.t.length && S.t[j] < lo) j++;
    if (j) { S.t.splice(0, j); S.v.splice(0, j); }
    let e = 0; while (e < E.t.length && E.t[e] < lo) e++;
    if (e) for (const k in E) E[k].splice(0, e);
  }

  // write the DOM only when a value changes: an unchanged page costs the browser nothing
  const shown = new Map();
  function setText(id, text) { if (shown.get(id) !== text) { shown.set(id, text); $(id).textContent = text; } }
  function setHidden(id, h) { const k = id + "#hidden"; if (shown.get(k) !== h) { shown.set(k, h); $(id).hidden = h; } }

  const fmt = (v, d) => (v === null || v === undefined || !isFinite(v)) ? "—" : Number(v).toFixed(d);

  function onSnapshot(s) {
    updates++;
    window.dashboardUpdates = updates;  // (not in the DOM: a DOM write per event would cost a frame)
    windowS = s.window_s || 60; severe = s.severe || 0.8;
    const est = s.estimate || [];
    const fresh = s.reset || s.epoch !== epoch || s.rows.length > 0 || s.severity.length > 0 || est.length > 0;
    if (s.reset || s.epoch !== epoch) { clear(); epoch = s.epoch; }
    if (probe.dataset.epoch !== String(epoch)) probe.dataset.epoch = String(epoch);
    for (const r of s.rows) { R.t.push(r[1]); R.bit.push(r[2]); R.top.push(r[3]); R.tob.push(r[4]); R.wob.push(r[5]); }
    for (const p of s.severity) { S.t.push(p[1]); S.v.push(p[2]); }
    // estimate rows: seq, t_s, bit_rad_s, bit_std_rad_s, tob_nm, severity (SI; null: rejected or lost)
    const ok = (v) => v !== null && v !== undefined && isFinite(v);
    for (const p of est) {
      const b = ok(p[2]) ? p[2] * RPM : null, sd = ok(p[3]) && b !== null ? 2 * p[3] * RPM : null;
      E.t.push(p[1]); E.bit.push(b); E.lo.push(sd === null ? null : b - sd); E.hi.push(sd === null ? null : b + sd);
      E.sev.push(ok(p[5]) ? p[5] : null);
    }
    totals.est += est.length;
    totals.speed += s.rows.length; totals.tob += s.rows.length; totals.wob += s.rows.length; totals.sev += s.severity.length;
    const tLast = Math.max(R.t.length ? R.t[R.t.length - 1] : -Infinity, E.t.length ? E.t[E.t.length - 1] : -Infinity);
    if (isFinite(tLast)) trim(tLast);
    last = s;
    twins(s);
    // tiles and charts change in one frame (one frame per update, never two): see draw()
    tilesPending = true;
    if (fresh) chartsPending = true;
    scheduleDraw();
  }

  function twins(s) {
    const sel = $("twin");
    const names = s.namespaces || [];
    sel.hidden = names.length < 2;
    if (sel.options.length !== names.length || [...sel.options].some((o, i) => o.value !== names[i])) {
      sel.innerHTML = "";
      for (const n of names) { const o = document.createElement("option"); o.value = n; o.textContent = n || "/"; sel.appendChild(o); }
    }
    if (s.ns !== null && s.ns !== undefined) sel.value = s.ns;
  }

  function setStatus(kind, text) {
    const el = $("status");
    if (el.className !== "pill " + kind) el.className = "pill " + kind;
    setText("status", text);
    const st = kind === "live" || kind === "warn" || kind === "fault" ? "live" : kind;
    if (probe.dataset.status !== st) probe.dataset.status = st;
  }

  function tiles(s) {
    const u = s.units || { tob: "kN m", tob_scale: 1e-3, wob: "kN", wob_scale: 1e-3 };
    const L = s.latest || {}, P = s.plant || {}, K = s.controller || {}, T = s.time || {};
    const waiting = s.status !== "live";
    setHidden("waiting", !waiting);
    setText("waiting-why", s.reason || "");
    const level = P.level || "";
    if (waiting) setStatus("waiting", "waiting");
    else if (level === "ERROR" || P.fault && P.fault !== "None") setStatus("fault", "fault");
    else if (P.fallback_active === "True") setStatus("warn", "fallback");
    else if (level === "WARN") setStatus("warn", "live · warn");
    else setStatus("live", "live");
    setText("v-bit", fmt(L.bit_rpm, 1));
    setText("v-top", fmt(L.top_rpm, 1));
    const tobD = u.tob_scale === 1 ? 1 : 2, wobD = u.wob_scale === 1 ? 0 : 1;
    setText("v-tob", L.tob_nm == null ? "—" : fmt(L.tob_nm * u.tob_scale, tobD));
    setText("v-wob", L.wob_n == null ? "—" : fmt(L.wob_n * u.wob_scale, wobD));
    setText("u-tob", u.tob); setText("cu-tob", u.tob);
    setText("u-wob", u.wob); setText("cu-wob", u.wob);
    setText("v-sev", fmt(L.severity, 2));
    const LE = L.estimate;  // the estimator's latest: beside the DMM's readouts
    setHidden("u-est-bit", !LE); setHidden("u-est-sev", !LE);
    // (inline, short: a tile is one line of unit; "± 2 std" as on the chart)
    setText("u-sev", LE ? "SSS" : "SSS (severe > 0.8)");
    if (LE) {
      setText("u-est-bit", " · est " + fmt(LE.bit_rad_s == null ? null : LE.bit_rad_s * RPM, 1) + " ± " +
        fmt(LE.bit_std_rad_s == null ? null : 2 * LE.bit_std_rad_s * RPM, 1));
      setText("u-est-sev", " · estimate " + fmt(LE.severity, 2));
    }
    const sev = L.severity > severe;
    if ($("t-sev").classList.contains("severe") !== sev) $("t-sev").classList.toggle("severe", sev);
    const setRpm = K.set_speed_rpm || P.set_speed_rpm;
    setText("v-ctrl", K.strategy || "—");
    setText("u-ctrl", "set speed " + (setRpm ? fmt(Number(setRpm), 1) : "—") + " rpm" +
      (K.level && K.level !== "OK" ? " · " + K.level : ""));
    const th = $("t-health"), cls = "tile " + (level ? (level === "OK" ? "ok" : level === "WARN" ? "warn" : "fault") : "");
    if (th.className !== cls) th.className = cls;
    if (level) {
      setText("v-health", level + (P.fallback_active === "True" ? " · fallback " + (P.fallback || "") : ""));
      setText("u-health", "watchdog trips " + (P.watchdog_trips || 0) + " · " + (P.message || ""));
    } else { setText("v-health", "—"); setText("u-health", "no /diagnostics yet"); }
    let clock = "—";
    if (T.sim_s != null) {
      clock = "sim " + fmt(T.sim_s, 1) + " s";
      if (T.wall_s != null) clock += " · wall " + fmt(T.wall_s, 1) + " s";
      if (T.realtime_factor != null) clock += " · " + fmt(T.realtime_factor, 1) + "× real time";
      if (T.mode) clock += " · " + T.mode;
    }
    setText("clock", (s.ns ? s.ns + " · " : "") + clock);
    setText("base", T.base === "wall" ? "wall time (no /clock)" : "sim time");
  }

  function scheduleDraw() {
    if (drawPending) return;
    drawPending = true;
    const wait = Math.max(0, 95 - (performance.now() - lastDraw));
    setTimeout(() => requestAnimationFrame(draw), wait);
  }

  function niceStep(span, n) {
    const raw = span / Math.max(1, n), p = Math.pow(10, Math.floor(Math.log10(raw))), f = raw / p;
    return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
  }

  // series: [{x: [], y: [], color, width, dash}], opts: {tEnd, hlines: [{y, color, dash}], ymin, ymax,
  // bands: [{x: [], lo: [], hi: [], color}]: filled between lo and hi (a null ends a piece)}; the bands drawn
  function chart(cv, series, opts) {
    const dpr = window.devicePixelRatio || 1, w = cv.clientWidth, h = cv.clientHeight;
    if (cv.width !== Math.round(w * dpr) || cv.height !== Math.round(h * dpr)) { cv.width = Math.round(w * dpr); cv.height = Math.round(h * dpr); }
    const g = cv.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const fs = Math.max(10, Math.min(18, h / 14));
    g.font = fs + "px system-ui, sans-serif";
    const padL = fs * 3.6, padR = fs * 0.6, padT = fs * 0.5, padB = fs * 1.6;
    const tEnd = opts.tEnd, t0 = tEnd - windowS;
    let lo = Infinity, hi = -Infinity;
    for (const s of series) for (let i = 0; i < s.y.length; i++) { const v = s.y[i]; if (v != null && isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; } }
    const bands = opts.bands || [];
    for (const b of bands) for (let i = 0; i < b.x.length; i++) { if (b.lo[i] != null && b.lo[i] < lo) lo = b.lo[i]; if (b.hi[i] != null && b.hi[i] > hi) hi = b.hi[i]; }
    for (const l of opts.hlines || []) { if (l.y < lo) lo = l.y; if (l.y > hi) hi = l.y; }
    if (opts.ymin != null) lo = Math.min(lo, opts.ymin);
    if (opts.ymax != null) hi = Math.max(hi, opts.ymax);
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-9) { hi += 0.5 + Math.abs(hi) * 0.05; lo -= 0.5 + Math.abs(lo) * 0.05; }
    const m = (hi - lo) * 0.06; lo -= m; hi += m;
    const X = (t) => padL + (t - t0) / windowS * (w - padL - padR), Y = (v) => padT + (hi - v) / (hi - lo) * (h - padT - padB);
    g.strokeStyle = C.line; g.fillStyle = C.dim; g.lineWidth = 1;
    const st = niceStep(hi - lo, Math.max(2, Math.floor((h - padT - padB) / (fs * 2.5))));
    g.textAlign = "right"; g.textBaseline = "middle";
    for (let v = Math.ceil(lo / st) * st; v <= hi; v += st) {
      const y = Math.round(Y(v)) + 0.5; g.beginPath(); g.moveTo(padL, y); g.lineTo(w - padR, y); g.stroke();
      g.fillText(Math.abs(st) >= 1 ? v.toFixed(0) : v.toFixed(Math.min(3, Math.ceil(-Math.log10(st)))), padL - fs * 0.3, y);
    }
    g.textAlign = "center"; g.textBaseline = "top";
    for (let k = 0; k <= 6; k++) { const t = t0 + k * windowS / 6, x = X(t); g.fillText((k === 6 ? "0" : "-" + (windowS - k * windowS / 6).toFixed(0)) + (k === 0 ? " s" : ""), x, h - padB + fs * 0.3); }
    for (const l of opts.hlines || []) {
      g.save(); g.strokeStyle = l.color; g.lineWidth = 1.5; g.setLineDash(l.dash || [6, 4]);
      g.beginPath(); g.moveTo(padL, Y(l.y)); g.lineTo(w - padR, Y(l.y)); g.stroke(); g.restore();
    }
    g.save(); g.beginPath(); g.rect(padL, padT, w - padL - padR, h - padT - padB); g.clip();
    let drawn = 0;
    for (const b of bands) {
      // one polygon per run of points with both bounds: the upper edge forward, the lower edge back
      g.save(); g.fillStyle = b.color; g.globalAlpha = 0.25;
      let i = 0;
      while (i < b.x.length) {
        while (i < b.x.length && (b.lo[i] == null || b.hi[i] == null)) i++;
        let j = i; while (j < b.x.length && b.lo[j] != null && b.hi[j] != null) j++;
        if (j - i >= 2) {
          g.beginPath(); g.moveTo(X(b.x[i]), Y(b.hi[i]));
          for (let k = i + 1; k < j; k++) g.lineTo(X(b.x[k]), Y(b.hi[k]));
          for (let k = j - 1; k >= i; k--) g.lineTo(X(b.x[k]), Y(b.lo[k]));
          g.closePath(); g.fill(); drawn++;
        }
        i = j;
      }
      g.restore();
    }
    for (const s of series) {
      g.strokeStyle = s.color; g.lineWidth = s.width || 1.6; g.setLineDash(s.dash || []);
      g.beginPath();
      // min/max per pixel column keeps the stick-slip peaks when points outnumber pixels
      let col = null, cmin = 0, cmax = 0, first = true;
      const flush = () => { if (col === null) return; if (first) { g.moveTo(col, Y(cmin)); first = false; } else g.lineTo(col, Y(cmin)); if (cmax !== cmin) g.lineTo(col, Y(cmax)); };
      for (let i = 0; i < s.x.length; i++) {
        const v = s.y[i]; if (v == null || !isFinite(v)) continue;
        const c = Math.round(X(s.x[i]));
        if (c !== col) { flush(); col = c; cmin = v; cmax = v; } else { if (v < cmin) cmin = v; if (v > cmax) cmax = v; }
      }
      flush(); g.stroke();
    }
    g.restore();
    return drawn;
  }

  function draw() {
    drawPending = false; lastDraw = performance.now();
    if (tilesPending && last) { tilesPending = false; tiles(last); }
    if (!chartsPending) return;
    chartsPending = false;
    const tEnd = R.t.length ? Math.max(R.t[R.t.length - 1], E.t.length ? E.t[E.t.length - 1] : -Infinity)
      : (E.t.length ? E.t[E.t.length - 1] : (S.t.length ? S.t[S.t.length - 1] : windowS));
    const u = (last && last.units) || { tob_scale: 1e-3, wob_scale: 1e-3 };
    const setRpm = last && (Number((last.controller || {}).set_speed_rpm) || Number((last.plant || {}).set_speed_rpm));
    // the estimate (when an estimator runs): its band (mean -+ 2 std) under the DMM truth, its mean over it
    const hasEst = E.t.length > 0;
    setHidden("k-est", !hasEst); setHidden("k-est-sev", !hasEst);
    const speed = [{ x: R.t, y: R.top, color: C.top, width: 1.4 }, { x: R.t, y: R.bit, color: C.bit, width: 1.8 }];
    if (hasEst) speed.push({ x: E.t, y: E.bit, color: C.est, width: 1.4, dash: [5, 3] });
    const bands = chart($("c-speed"), speed, { tEnd, ymin: 0, hlines: setRpm ? [{ y: setRpm, color: C.set, dash: [3, 4] }] : [],
      bands: hasEst ? [{ x: E.t, lo: E.lo, hi: E.hi, color: C.est }] : [] });
    probe.dataset.speedSeries = String(speed.length); probe.dataset.estBands = String(bands);
    chart($("c-tob"), [{ x: R.t, y: R.tob.map((v) => v == null ? null : v * u.tob_scale), color: C.tob }], { tEnd, ymin: 0 });
    chart($("c-wob"), [{ x: R.t, y: R.wob.map((v) => v == null ? null : v * u.wob_scale), color: C.wob }], { tEnd, ymin: 0 });
    const sevSeries = [{ x: S.t, y: S.v, color: C.sev, width: 2 }];
    if (hasEst) sevSeries.push({ x: E.t, y: E.sev, color: C.est, width: 1.4, dash: [5, 3] });
    chart($("c-sev"), sevSeries, { tEnd, ymin: 0, ymax: 1.0, hlines: [{ y: severe, color: C.severe }] });
    for (const [id, n, k] of [["c-speed", R.t.length, "speed"], ["c-tob", R.t.length, "tob"], ["c-wob", R.t.length, "wob"], ["c-sev", S.t.length, "sev"], ["c-speed", E.t.length, "est"]]) {
      probe.dataset[k + "Points"] = String(n); probe.dataset[k + "Total"] = String(totals[k]);
    }
  }

  function connect() {
    const es = new EventSource("events" + (ns !== null ? "?ns=" + encodeURIComponent(ns) : ""));
    es.onmessage = (ev) => { try { onSnapshot(JSON.parse(ev.data)); } catch (e) { console.error(e); } };
    es.onerror = () => { setStatus("waiting", "view offline"); setHidden("waiting", false); setText("waiting-why", "the view server does not answer; retrying"); };
    $("twin").onchange = (e) => { ns = e.target.value; es.close(); epoch = -1; clear(); connect(); };
  }
  window.addEventListener("resize", () => { chartsPending = true; scheduleDraw(); });
  connect();
  scheduleDraw();
})();
