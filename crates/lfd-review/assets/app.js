// lfd review page: draws one execution's ground path coloured by support or
// by the sub-policy (source) that predicted each step, plays it back with
// interactive tagging, selects segments on the path or on the speed
// timeline (with a teacher's takeovers banded on both and marked T on the
// path), draws a racetrack run's track under the path (borders, the
// borders moved in by the robot's radius, centreline, start and finish),
// offers the feedback the reviewed policy's kind uses (each with
// what it will do), previews an item, and saves the annotation file through
// the server's JSON API. No library, no
// network beyond this server (the Content-Security-Policy enforces it).
'use strict';

(function () {
  const COLORS = ['#111111', '#1e3a8a', '#60a5fa'];
  const NONE_COLOR = '#a3a3a3';
  const KIND_COLORS = { critique: '#dc2626', credit: '#16a34a', operator: '#9333ea' };
  const SELECT_COLOR = 'rgba(245, 158, 11, 0.55)';
  // Where a teacher took over from the runtime (lfd-teleop, key t).
  const TAKEOVER_COLOR = '#ea580c';
  const BALL_COLOR = '#7c3aed';
  // A racetrack's surface, borders, inset borders and centreline.
  const TRACK = { surface: '#eef1f5', border: '#475569', inset: '#94a3b8', centre: '#cbd5e1', start: '#16a34a', finish: '#111111' };
  const SUB_COLORS = ['#0d9488', '#db2777', '#65a30d', '#7c3aed', '#0284c7', '#a16207'];
  const CHUNK = 512;
  const PICK_PX = 12;

  const $ = (id) => document.getElementById(id);
  const el = (tag, attrs, text) => {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === 'class') e.className = v; else e.setAttribute(k, v);
    }
    if (text !== undefined) e.textContent = text;
    return e;
  };

  // ---- state -------------------------------------------------------------
  const S = {
    data: null, n: 0,
    view: { s: 1, ox: 0, oy: 0 },
    sel: null,            // [i0, i1] positions, inclusive
    items: [],            // ItemJson (server shape) + range
    editing: -1,          // index of the item being edited
    choice: null,         // {feedback, operator, param}
    preview: null,        // server preview response for the current choice
    ghost: null,          // dead-reckoned corrected path [[x,y]...]
    playing: false, playT: 0, playhead: 0, speed: 1, lastFrame: 0,
    tags: [], tagStart: null,
    dirty: false,
    drag: null,
    colorMode: 'support', // or 'sub_policy'
    zooming: 0, needs: true, staticMap: null, staticView: null, playLayer: null, staticTime: null,
    perf: null,
  };

  // ---- API ---------------------------------------------------------------
  async function api(path, body) {
    const opts = body === undefined ? {} : {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
    };
    const r = await fetch(path, opts);
    let j = null;
    try { j = await r.json(); } catch (e) { j = { ok: false, error: 'server answered ' + r.status }; }
    j.status = r.status;
    return j;
  }

  // ---- geometry ----------------------------------------------------------
  const X = (x) => S.view.ox + S.view.s * x;
  const Y = (y) => S.view.oy - S.view.s * y;
  const Wx = (px) => (px - S.view.ox) / S.view.s;
  const Wy = (py) => (S.view.oy - py) / S.view.s;

  function canvasSize(c) {
    const r = c.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(r.width * dpr)), h = Math.max(1, Math.round(r.height * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    return { w: r.width, h: r.height, dpr };
  }

  function fitView() {
    const d = S.data, st = d.steps;
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    const add = (x, y) => { if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y; };
    for (let i = 0; i < S.n; i++) add(st.x[i], st.y[i]);
    if ($('show-demos').checked) for (const dm of d.demos) for (let i = 0; i < dm.x.length; i++) add(dm.x[i], dm.y[i]);
    if (d.goal) add(d.goal[0], d.goal[1]);
    if (d.trajectory) for (const p of d.trajectory) add(p[0], p[1]);
    if (d.ball) for (const p of d.ball) if (p) add(p[0], p[1]);
    if (d.track) for (const side of [d.track.left, d.track.right]) for (const p of side) add(p[0], p[1]);
    const { w, h } = canvasSize($('map'));
    const pad = 40;
    const sx = (w - 2 * pad) / Math.max(x1 - x0, 1e-3), sy = (h - 2 * pad - 20) / Math.max(y1 - y0, 1e-3);
    const s = Math.min(sx, sy);
    S.view = { s, ox: w / 2 - s * (x0 + x1) / 2, oy: (h + 20) / 2 + s * (y0 + y1) / 2 };
    S.staticMap = null; S.needs = true;
  }

  // Nearest path position to a canvas point; distance in px.
  function nearest(px, py) {
    const st = S.data.steps; let best = 0, bd = Infinity;
    for (let i = 0; i < S.n; i++) {
      const dx = X(st.x[i]) - px, dy = Y(st.y[i]) - py, d = dx * dx + dy * dy;
      if (d < bd) { bd = d; best = i; }
    }
    return { i: best, d: Math.sqrt(bd) };
  }

  function indexAtTime(t) {
    const ts = S.data.steps.t_s; let lo = 0, hi = S.n - 1;
    if (t <= ts[0]) return 0; if (t >= ts[hi]) return hi;
    while (hi - lo > 1) { const m = (lo + hi) >> 1; if (ts[m] <= t) lo = m; else hi = m; }
    return (t - ts[lo] < ts[hi] - t) ? lo : hi;
  }

  // ---- map drawing -------------------------------------------------------
  function strokeRange(ctx, i0, i1, colorOf, width, alpha) {
    // Consecutive segments of one colour share a path.
    const st = S.data.steps;
    ctx.lineWidth = width; ctx.lineCap = 'round'; ctx.lineJoin = 'round'; ctx.globalAlpha = alpha;
    let i = i0;
    while (i < i1) {
      const c = colorOf(i); let j = i;
      ctx.beginPath(); ctx.moveTo(X(st.x[i]), Y(st.y[i]));
      while (j < i1 && colorOf(j) === c) { j++; ctx.lineTo(X(st.x[j]), Y(st.y[j])); }
      ctx.strokeStyle = c; ctx.stroke(); i = j;
    }
    ctx.globalAlpha = 1;
  }
  const supportColor = (i) => { const c = S.data.steps.class[i]; return c >= 0 ? COLORS[c] : NONE_COLOR; };
  const subColor = (i) => { const k = S.data.steps.sub_policy[i]; return k >= 0 ? SUB_COLORS[k % SUB_COLORS.length] : NONE_COLOR; };
  // The path's colour: support class (default) or predicting sub-policy.
  const pathColor = (i) => (S.colorMode === 'sub_policy' ? subColor(i) : supportColor(i));

  // Appends a polyline to the current path (a new subpath).
  function polyline(ctx, pts) {
    pts.forEach((p, i) => { const x = X(p[0]), y = Y(p[1]); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
  }

  // A racetrack run's track, under everything: its surface, its borders
  // (solid), the borders moved in by the robot's radius (dashed: where the
  // robot's centre must stay), its centreline (dotted), and the start
  // (green) and finish (black) lines of an open track.
  function drawTrack(ctx, t) {
    const n = t.left.length;
    if (n < 2) return;
    ctx.save(); ctx.lineJoin = 'round'; ctx.lineCap = 'butt';
    ctx.beginPath();
    if (t.closed) { polyline(ctx, t.left); ctx.closePath(); polyline(ctx, t.right); ctx.closePath(); }
    else { polyline(ctx, t.left.concat(t.right.slice().reverse())); ctx.closePath(); }
    ctx.fillStyle = TRACK.surface; ctx.fill('evenodd');
    ctx.strokeStyle = TRACK.centre; ctx.lineWidth = 1; ctx.setLineDash([2, 5]);
    ctx.beginPath(); polyline(ctx, t.centreline); if (t.closed) ctx.closePath(); ctx.stroke();
    if (t.inset) {
      ctx.strokeStyle = TRACK.inset; ctx.lineWidth = 1.2; ctx.setLineDash([6, 4]);
      for (const side of [t.inset.left, t.inset.right]) { ctx.beginPath(); polyline(ctx, side); if (t.closed) ctx.closePath(); ctx.stroke(); }
    }
    ctx.setLineDash([]);
    ctx.strokeStyle = TRACK.border; ctx.lineWidth = 2;
    for (const side of [t.left, t.right]) { ctx.beginPath(); polyline(ctx, side); if (t.closed) ctx.closePath(); ctx.stroke(); }
    if (!t.closed) {
      ctx.lineWidth = 3;
      for (const [k, color] of [[0, TRACK.start], [n - 1, TRACK.finish]]) {
        ctx.strokeStyle = color; ctx.beginPath(); polyline(ctx, [t.left[k], t.right[k]]); ctx.stroke();
      }
    }
    ctx.restore();
  }

  function renderStaticMap() {
    const c = $('map'); const { w, h, dpr } = canvasSize(c);
    const off = S.staticMap && S.staticMap.width === c.width && S.staticMap.height === c.height
      ? S.staticMap : document.createElement('canvas');
    off.width = c.width; off.height = c.height;
    const ctx = off.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = '#ffffff'; ctx.fillRect(0, 0, w, h);
    drawGrid(ctx, w, h);
    const d = S.data, st = d.steps;
    if (d.track) drawTrack(ctx, d.track);
    if ($('show-demos').checked) {
      ctx.strokeStyle = '#cbd5e1'; ctx.lineWidth = 2; ctx.lineJoin = 'round';
      for (const dm of d.demos) {
        ctx.beginPath();
        for (let i = 0; i < dm.x.length; i++) { const x = X(dm.x[i]), y = Y(dm.y[i]); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); }
        ctx.stroke();
      }
    }
    // The reference path of trajectory following, dashed, under everything.
    if (d.trajectory) {
      ctx.save();
      ctx.strokeStyle = '#dc2626'; ctx.lineWidth = 1.5; ctx.setLineDash([6, 4]);
      ctx.beginPath();
      d.trajectory.forEach((p, i) => { const x = X(p[0]), y = Y(p[1]); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
      ctx.stroke();
      ctx.restore();
    }
    // Ball interception: the ball where the robot's sensor saw it, one
    // step to the next, with a tick every half second (thesis Fig. 3.4
    // draws the robot's and the ball's paths so).
    if (d.ball) {
      ctx.save();
      ctx.strokeStyle = BALL_COLOR; ctx.lineWidth = 1.8; ctx.setLineDash([2, 3]);
      ctx.beginPath(); let on = false;
      d.ball.forEach((p) => { if (!p) { on = false; return; } const x = X(p[0]), y = Y(p[1]); if (on) ctx.lineTo(x, y); else ctx.moveTo(x, y); on = true; });
      ctx.stroke(); ctx.setLineDash([]);
      const ts = st.t_s; let last = -Infinity;
      ctx.fillStyle = BALL_COLOR;
      d.ball.forEach((p, i) => { if (!p || ts[i] - last < 0.5) return; last = ts[i]; ctx.beginPath(); ctx.arc(X(p[0]), Y(p[1]), 2.5, 0, 2 * Math.PI); ctx.fill(); });
      ctx.restore();
    }
    // Items underneath the path.
    S.items.forEach((it, k) => {
      if (!it.range || k === S.editing) return;
      strokeRange(ctx, it.range[0], Math.max(it.range[1], it.range[0] + 1), () => KIND_COLORS[it.feedback], 11, 0.28);
    });
    // Takeovers underneath the path: a wide band, and a `T` where each began.
    for (const tk of d.takeovers) strokeRange(ctx, tk.first, Math.max(tk.last, tk.first + 1), () => TAKEOVER_COLOR, 8, 0.3);
    const played = S.playhead > 0 || S.playing;
    strokeRange(ctx, 0, S.n - 1, pathColor, 2.5, played ? 0.3 : 1);
    if ($('show-ticks').checked) {
      ctx.strokeStyle = '#64748b'; ctx.lineWidth = 1.3; ctx.beginPath();
      let lx = -1e9, ly = -1e9;
      for (let i = 0; i < S.n; i++) {
        const x = X(st.x[i]), y = Y(st.y[i]);
        if ((x - lx) * (x - lx) + (y - ly) * (y - ly) < 900) continue;
        lx = x; ly = y; const th = st.theta[i];
        // A chevron pointing along the heading.
        const tx = x + 5 * Math.cos(th), ty = y - 5 * Math.sin(th);
        ctx.moveTo(tx + 7 * Math.cos(th + 2.6), ty - 7 * Math.sin(th + 2.6)); ctx.lineTo(tx, ty);
        ctx.lineTo(tx + 7 * Math.cos(th - 2.6), ty - 7 * Math.sin(th - 2.6));
      }
      ctx.stroke();
    }
    if (d.sub_policies.length && $('show-subpolicy').checked && S.colorMode !== 'sub_policy') {
      let lx = -1e9, ly = -1e9;
      for (let i = 0; i < S.n; i++) {
        const x = X(st.x[i]), y = Y(st.y[i]);
        if ((x - lx) * (x - lx) + (y - ly) * (y - ly) < 49) continue;
        lx = x; ly = y; const k = st.sub_policy[i]; if (k < 0) continue;
        // A dot to the left of the heading, so it does not hide the colour.
        const th = st.theta[i];
        ctx.fillStyle = SUB_COLORS[k % SUB_COLORS.length];
        ctx.beginPath(); ctx.arc(x - 5 * Math.sin(th), y - 5 * Math.cos(th), 1.8, 0, 2 * Math.PI); ctx.fill();
      }
    }
    // Tags.
    ctx.fillStyle = '#f59e0b';
    for (const t of S.tags) { const x = X(st.x[t]), y = Y(st.y[t]); ctx.beginPath(); ctx.moveTo(x, y - 9); ctx.lineTo(x - 4, y - 16); ctx.lineTo(x + 4, y - 16); ctx.closePath(); ctx.fill(); }
    for (const tk of d.takeovers) marker(ctx, X(st.x[tk.first]), Y(st.y[tk.first]), TAKEOVER_COLOR, 'T');
    // Start, end and goal.
    marker(ctx, X(st.x[0]), Y(st.y[0]), '#16a34a', 'S');
    marker(ctx, X(st.x[S.n - 1]), Y(st.y[S.n - 1]), '#334155', 'E');
    // A ball run's goal is only where the ball started: the ball's path
    // and its `B` marker show it.
    if (d.ball) {
      const first = d.ball.find((p) => p), last = [...d.ball].reverse().find((p) => p);
      if (first) marker(ctx, X(first[0]), Y(first[1]), BALL_COLOR, 'B');
      if (last) { ctx.strokeStyle = BALL_COLOR; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(X(last[0]), Y(last[1]), 6, 0, 2 * Math.PI); ctx.stroke(); }
    } else if (d.goal) {
      const gx = X(d.goal[0]), gy = Y(d.goal[1]), th = d.goal[2];
      ctx.strokeStyle = '#dc2626'; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(gx, gy, 9, 0, 2 * Math.PI); ctx.moveTo(gx - 5, gy - 5); ctx.lineTo(gx + 5, gy + 5); ctx.moveTo(gx + 5, gy - 5); ctx.lineTo(gx - 5, gy + 5);
      ctx.moveTo(gx, gy); ctx.lineTo(gx + 20 * Math.cos(th), gy - 20 * Math.sin(th)); ctx.stroke();
      ctx.fillStyle = '#dc2626'; ctx.font = '11px sans-serif'; ctx.fillText('goal', gx + 11, gy + 14);
    }
    S.staticMap = off; S.staticView = Object.assign({}, S.view); S.playLayer = null;
  }

  // The played part of the path, drawn incrementally: each frame strokes
  // only the segments the playhead passed since the last one.
  function updatePlayLayer(dpr) {
    const sm = S.staticMap; let L = S.playLayer;
    if (!L || L.upto > S.playhead) {
      const cv = L ? L.canvas : document.createElement('canvas');
      cv.width = sm.width; cv.height = sm.height; // also clears it
      L = S.playLayer = { canvas: cv, upto: 0 };
    }
    if (S.playhead > L.upto) {
      const ctx = L.canvas.getContext('2d'); ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      const v = S.view; S.view = S.staticView;
      strokeRange(ctx, L.upto, S.playhead, pathColor, 2.5, 1);
      S.view = v; L.upto = S.playhead;
    }
  }

  function marker(ctx, x, y, color, label) {
    ctx.fillStyle = color; ctx.beginPath(); ctx.arc(x, y, 8, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = '#fff'; ctx.font = 'bold 10px sans-serif'; ctx.textAlign = 'center'; ctx.textBaseline = 'middle';
    ctx.fillText(label, x, y + 0.5); ctx.textAlign = 'start'; ctx.textBaseline = 'alphabetic';
  }

  function drawGrid(ctx, w, h) {
    // A metric grid with a step of 1, 2 or 5 times a power of ten, ~80 px apart.
    const raw = 80 / S.view.s, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw) || 10 * p;
    ctx.strokeStyle = '#f1f5f9'; ctx.lineWidth = 1; ctx.beginPath();
    for (let x = Math.floor(Wx(0) / step) * step; X(x) <= w; x += step) { ctx.moveTo(X(x), 0); ctx.lineTo(X(x), h); }
    for (let y = Math.floor(Wy(h) / step) * step; Y(y) >= 0; y += step) { ctx.moveTo(0, Y(y)); ctx.lineTo(w, Y(y)); }
    ctx.stroke();
    ctx.fillStyle = '#334155'; ctx.fillRect(w - 20 - step * S.view.s, h - 36, step * S.view.s, 3);
    ctx.font = '11px sans-serif'; ctx.fillText(fmt(step) + ' m', w - 20 - step * S.view.s, h - 40);
  }

  function drawMap() {
    const c = $('map'); const { dpr } = canvasSize(c);
    if (!S.staticMap || S.staticMap.width !== c.width || S.staticMap.height !== c.height || (S.staticView.s !== S.view.s && !S.zooming)) renderStaticMap();
    // While panning or zooming, the cached layers are moved and scaled, not
    // redrawn; they are redrawn when the gesture ends.
    const k = S.view.s / S.staticView.s;
    const dx = (S.view.ox - k * S.staticView.ox) * dpr, dy = (S.view.oy - k * S.staticView.oy) * dpr;
    const ctx = c.getContext('2d');
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    if (dx || dy || k !== 1) { ctx.fillStyle = '#ffffff'; ctx.fillRect(0, 0, c.width, c.height); }
    ctx.setTransform(k, 0, 0, k, dx, dy);
    ctx.drawImage(S.staticMap, 0, 0);
    if (S.playhead > 0 || S.playing) { updatePlayLayer(dpr); ctx.drawImage(S.playLayer.canvas, 0, 0); }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const st = S.data.steps;
    if (S.sel) {
      const [a, b] = S.sel;
      strokeRange(ctx, a, Math.max(b, a + 1), () => SELECT_COLOR, 9, 1);
      for (const i of [a, b]) { ctx.fillStyle = '#b45309'; ctx.beginPath(); ctx.arc(X(st.x[i]), Y(st.y[i]), 4, 0, 2 * Math.PI); ctx.fill(); }
    }
    if (S.ghost) {
      ctx.strokeStyle = '#c026d3'; ctx.lineWidth = 2; ctx.setLineDash([6, 4]); ctx.beginPath();
      S.ghost.forEach((p, k) => { if (k) ctx.lineTo(X(p[0]), Y(p[1])); else ctx.moveTo(X(p[0]), Y(p[1])); });
      ctx.stroke(); ctx.setLineDash([]);
    }
    // The ball at the playhead, as the robot saw it then.
    const bp = S.data.ball && S.data.ball[S.playhead];
    if (bp) { ctx.fillStyle = BALL_COLOR; ctx.beginPath(); ctx.arc(X(bp[0]), Y(bp[1]), 6, 0, 2 * Math.PI); ctx.fill(); }
    // The robot at the playhead.
    const i = S.playhead, x = X(st.x[i]), y = Y(st.y[i]), th = st.theta[i];
    ctx.fillStyle = '#f97316'; ctx.strokeStyle = '#7c2d12'; ctx.lineWidth = 1.5; ctx.beginPath();
    ctx.moveTo(x + 12 * Math.cos(th), y - 12 * Math.sin(th));
    ctx.lineTo(x + 7 * Math.cos(th + 2.5), y - 7 * Math.sin(th + 2.5));
    ctx.lineTo(x + 7 * Math.cos(th - 2.5), y - 7 * Math.sin(th - 2.5));
    ctx.closePath(); ctx.fill(); ctx.stroke();
  }

  // ---- timeline ----------------------------------------------------------
  const TL = { left: 48, right: 12, top: 8, strip: 7 };
  function tlX(i, w) { const ts = S.data.steps.t_s, t0 = ts[0], t1 = ts[S.n - 1] || t0 + 1; return TL.left + (ts[i] - t0) / Math.max(t1 - t0, 1e-9) * (w - TL.left - TL.right); }
  function tlIndex(px, w) { const ts = S.data.steps.t_s, t0 = ts[0], t1 = ts[S.n - 1]; return indexAtTime(t0 + (px - TL.left) / (w - TL.left - TL.right) * (t1 - t0)); }
  function lanes(h) {
    const strips = 2 * TL.strip + 6, lh = (h - TL.top - strips - 14) / 2;
    return [{ top: TL.top, h: lh }, { top: TL.top + lh + 6, h: lh }, { strip: TL.top + 2 * lh + 10 }];
  }

  function renderStaticTime() {
    const c = $('timeline'); const { w, h, dpr } = canvasSize(c);
    const off = document.createElement('canvas'); off.width = c.width; off.height = c.height;
    const ctx = off.getContext('2d'); ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, w, h);
    const d = S.data, st = d.steps, L = lanes(h);
    S.items.forEach((it, k) => {
      if (!it.range || k === S.editing) return;
      const x0 = tlX(it.range[0], w), x1 = tlX(it.range[1], w);
      ctx.fillStyle = KIND_COLORS[it.feedback]; ctx.globalAlpha = 0.15; ctx.fillRect(x0, TL.top, Math.max(x1 - x0, 2), L[1].top + L[1].h - TL.top); ctx.globalAlpha = 1;
    });
    // Takeovers: a band over both lanes, labelled.
    for (const tk of d.takeovers) {
      const x0 = tlX(tk.first, w), x1 = tlX(tk.last, w);
      ctx.fillStyle = TAKEOVER_COLOR; ctx.globalAlpha = 0.14; ctx.fillRect(x0, TL.top, Math.max(x1 - x0, 2), L[1].top + L[1].h - TL.top); ctx.globalAlpha = 1;
      ctx.fillRect(x0, TL.top, Math.max(x1 - x0, 2), 3);
      ctx.font = '10px sans-serif'; ctx.fillText('takeover', x0 + 3, TL.top + 13);
    }
    for (let dim = 0; dim < Math.min(2, st.a.length); dim++) {
      const lane = L[dim], col = st.a[dim]; const r = range(col);
      lane.lo = r[0]; lane.hi = r[1];
      const yOf = (v) => lane.top + lane.h - (v - lane.lo) / Math.max(lane.hi - lane.lo, 1e-9) * lane.h;
      lane.yOf = yOf;
      ctx.strokeStyle = '#e2e8f0'; ctx.beginPath(); ctx.moveTo(TL.left, yOf(0)); ctx.lineTo(w - TL.right, yOf(0)); ctx.stroke();
      // Per-pixel min/max envelope, so 20,000 points cost as much as the width.
      ctx.strokeStyle = dim === 0 ? '#0f766e' : '#7c3aed'; ctx.lineWidth = 1.2; ctx.beginPath();
      let px = -1, mn = 0, mx = 0, first = true;
      for (let i = 0; i < S.n; i++) {
        const x = Math.round(tlX(i, w)), v = col[i];
        if (x !== px) {
          if (px >= 0) { ctx.lineTo(px, yOf(mn)); ctx.lineTo(px, yOf(mx)); }
          if (first) { ctx.moveTo(x, yOf(v)); first = false; }
          px = x; mn = v; mx = v;
        } else { if (v < mn) mn = v; if (v > mx) mx = v; }
      }
      if (px >= 0) { ctx.lineTo(px, yOf(mn)); ctx.lineTo(px, yOf(mx)); }
      ctx.stroke();
      ctx.fillStyle = '#475569'; ctx.font = '10px sans-serif';
      const dimName = d.action_dims[dim] ? d.action_dims[dim].name : 'a' + dim;
      ctx.fillText(dimName, 4, lane.top + 10); ctx.fillText(fmt(lane.hi), 4, lane.top + 22); ctx.fillText(fmt(lane.lo), 4, lane.top + lane.h);
    }
    // Support and sub-policy strips.
    const sy = L[2].strip;
    for (let i = 0; i < S.n; i++) {
      const x0 = tlX(i, w), x1 = i + 1 < S.n ? tlX(i + 1, w) : x0 + 1;
      ctx.fillStyle = supportColor(i); ctx.fillRect(x0, sy, Math.max(x1 - x0, 1), TL.strip);
      const k = st.sub_policy[i];
      if (k >= 0) { ctx.fillStyle = SUB_COLORS[k % SUB_COLORS.length]; ctx.fillRect(x0, sy + TL.strip + 2, Math.max(x1 - x0, 1), TL.strip - 2); }
    }
    ctx.fillStyle = '#475569'; ctx.font = '10px sans-serif'; ctx.fillText('support', 4, sy + 7);
    if (d.sub_policies.length) ctx.fillText(d.policy.kind === 'dwl' ? 'source' : 'policy', 4, sy + TL.strip + 8);
    ctx.fillStyle = '#f59e0b';
    for (const t of S.tags) { const x = tlX(t, w); ctx.fillRect(x - 1, TL.top, 2, 8); }
    S.staticTime = { canvas: off, lanes: L };
  }

  function range(col) {
    let lo = Infinity, hi = -Infinity;
    for (const v of col) { if (v < lo) lo = v; if (v > hi) hi = v; }
    if (S.preview && S.preview.points) for (const p of S.preview.points) for (const v of p.a) { if (v < lo) lo = v; if (v > hi) hi = v; }
    if (!(lo < hi)) { lo = (lo || 0) - 1; hi = (hi || 0) + 1; }
    lo = Math.min(lo, 0); hi = Math.max(hi, 0);
    const m = (hi - lo) * 0.08; return [lo - m, hi + m];
  }

  function drawTimeline() {
    const c = $('timeline'); const { w, h, dpr } = canvasSize(c);
    if (!S.staticTime || S.staticTime.canvas.width !== c.width || S.staticTime.canvas.height !== c.height) renderStaticTime();
    const ctx = c.getContext('2d'); ctx.setTransform(1, 0, 0, 1, 0, 0); ctx.drawImage(S.staticTime.canvas, 0, 0);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const L = S.staticTime.lanes;
    if (S.sel) {
      const x0 = tlX(S.sel[0], w), x1 = tlX(S.sel[1], w);
      ctx.fillStyle = SELECT_COLOR; ctx.globalAlpha = 0.45; ctx.fillRect(x0, TL.top, Math.max(x1 - x0, 2), h - TL.top - 4); ctx.globalAlpha = 1;
    }
    if (S.preview && S.preview.points && S.preview.points.length && S.preview.points[0].a.length) {
      const st = S.data.steps, byStep = new Map();
      for (const p of S.preview.points) byStep.set(p.step_index, p);
      ctx.setLineDash([4, 3]); ctx.lineWidth = 1.8; ctx.strokeStyle = '#c026d3';
      for (let dim = 0; dim < 2; dim++) {
        const lane = L[dim]; if (!lane.yOf) continue; ctx.beginPath(); let started = false;
        for (let i = S.preview.range[0]; i <= S.preview.range[1]; i++) {
          const p = byStep.get(st.step_index[i]); if (!p) continue;
          const x = tlX(i, w), y = lane.yOf(p.a[dim]);
          if (started) ctx.lineTo(x, y); else { ctx.moveTo(x, y); started = true; }
        }
        ctx.stroke();
      }
      ctx.setLineDash([]);
    }
    const x = tlX(S.playhead, w);
    ctx.strokeStyle = '#f97316'; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(x, 2); ctx.lineTo(x, h - 2); ctx.stroke();
  }

  // ---- frame loop --------------------------------------------------------
  function frame(now) {
    requestAnimationFrame(frame);
    if (!S.data) return;
    const rec = S.perf;
    if (rec) { if (rec.last) rec.intervals.push(now - rec.last); rec.last = now; }
    if (S.playing) {
      const dt = S.lastFrame ? (now - S.lastFrame) / 1000 : 0;
      S.playT += dt * S.speed;
      const ts = S.data.steps.t_s;
      if (S.playT >= ts[S.n - 1]) { S.playT = ts[S.n - 1]; setPlaying(false); }
      setPlayhead(indexAtTime(S.playT), false);
      if (S.tagStart !== null) S.sel = [Math.min(S.tagStart, S.playhead), Math.max(S.tagStart, S.playhead)];
      S.needs = true;
    }
    S.lastFrame = now;
    if (!S.needs) return;
    S.needs = false;
    const t0 = performance.now();
    drawMap(); drawTimeline();
    if (rec) rec.draws.push(performance.now() - t0);
  }

  function setPlayhead(i, fromUser) {
    S.playhead = Math.max(0, Math.min(S.n - 1, i));
    if (fromUser) S.playT = S.data.steps.t_s[S.playhead];
    $('scrub').value = String(S.playhead);
    $('clock').textContent = S.data.steps.t_s[S.playhead].toFixed(2) + ' s · step ' + S.data.steps.step_index[S.playhead];
    S.needs = true;
  }

  function setPlaying(on) {
    if (on && S.playhead >= S.n - 1) setPlayhead(0, true);
    const was = S.playhead > 0 || S.playing;
    S.playing = on; $('play').textContent = on ? '❚❚' : '▶'; $('play').setAttribute('aria-label', on ? 'pause' : 'play');
    if (was !== (S.playhead > 0 || S.playing)) S.staticMap = null;
    S.needs = true;
  }

  // ---- selection and tagging ---------------------------------------------
  function setSelection(a, b) {
    if (a === null) { S.sel = null; } else { S.sel = [Math.min(a, b), Math.max(a, b)]; }
    renderSelection(); refreshPreview(); S.needs = true;
  }

  function renderSelection() {
    const box = $('selection'), st = S.data.steps;
    if (!S.sel) { box.textContent = 'none: drag on the path or the timeline, or tag with T during playback'; $('add').disabled = true; return; }
    const [a, b] = S.sel;
    box.textContent = `steps ${st.step_index[a]}–${st.step_index[b]} · ${b - a + 1} points · ${st.t_s[a].toFixed(2)}–${st.t_s[b].toFixed(2)} s`;
    $('add').disabled = !S.choice;
  }

  function tag() {
    const i = S.playhead; S.tags.push(i); S.staticMap = null; S.staticTime = null;
    if (S.tagStart === null) { S.tagStart = i; S.sel = [i, i]; $('tagstate').textContent = 'tag: segment started at step ' + S.data.steps.step_index[i] + ' (T again to end it)'; }
    else { const a = S.tagStart; S.tagStart = null; $('tagstate').textContent = 'tag: segment ended'; setSelection(a, i); return; }
    renderSelection(); S.needs = true;
  }

  // ---- feedback choices ----------------------------------------------------
  function buildChoices() {
    const box = $('choices'); box.textContent = '';
    const ops = S.data.operator_set.operators;
    $('opset').textContent = S.data.operator_set.title + ' (' + S.data.operator_set.name + ')';
    // Only the feedback this policy kind uses, each under its one line of
    // what it will do; corrections list the operator set's operators.
    const entries = [];
    for (const f of S.data.feedback) {
      entries.push({ header: true, feedback: f.feedback, label: f.label, description: f.description });
      if (f.feedback === 'operator') {
        for (const o of ops) entries.push({ feedback: 'operator', operator: o.name, label: o.label, number: o.number, params: o.params, kind: o.kind });
      } else {
        entries.push({ feedback: f.feedback, label: f.feedback === 'critique' ? 'bad' : 'good', params: [] });
      }
    }
    let k = 0;
    entries.forEach((e) => {
      if (e.header) {
        const h = el('div', { class: 'offer kind-' + e.feedback, 'data-offer': e.feedback });
        h.appendChild(el('span', { class: 'offer-label' }, e.label));
        h.appendChild(el('span', { class: 'offer-desc' }, ': ' + e.description));
        box.appendChild(h); return;
      }
      k += 1;
      const row = el('label', { class: 'choice kind-' + e.feedback });
      const radio = el('input', { type: 'radio', name: 'choice', value: String(k - 1), 'data-feedback': e.feedback, 'data-operator': e.operator || '' });
      row.appendChild(radio);
      row.appendChild(el('span', { class: 'num' }, e.number === undefined || e.number === null ? '' : String(e.number)));
      row.appendChild(el('span', { class: 'lbl' }, e.label + (e.kind === 'observation' ? ' (changes observations)' : '')));
      let sel = null;
      if (e.params.length) {
        sel = el('select', { 'data-operator': e.operator, 'aria-label': e.operator + ' parameter' });
        for (const p of e.params) sel.appendChild(el('option', { value: p }, p));
        sel.addEventListener('change', () => { radio.checked = true; choose(e, sel.value); });
        row.appendChild(sel);
      }
      radio.addEventListener('change', () => { if (radio.checked) choose(e, sel ? sel.value : null); });
      box.appendChild(row);
    });
  }

  function choose(e, param) {
    S.choice = { feedback: e.feedback, operator: e.operator || null, param: param || null };
    renderSelection(); refreshPreview();
  }

  function setChoiceUI(item) {
    for (const r of document.querySelectorAll('input[name=choice]')) {
      const match = r.dataset.feedback === item.feedback && (item.feedback !== 'operator' || r.dataset.operator === item.operator);
      r.checked = match;
      if (match && item.param) { const s = r.parentElement.querySelector('select'); if (s) s.value = item.param; }
    }
    S.choice = { feedback: item.feedback, operator: item.operator || null, param: item.param || null };
    $('note').value = item.note || '';
  }

  function candidate() {
    if (!S.sel || !S.choice) return null;
    const st = S.data.steps;
    const it = { steps: [st.step_index[S.sel[0]], st.step_index[S.sel[1]]], feedback: S.choice.feedback };
    if (S.choice.feedback === 'operator') { it.operator = S.choice.operator; if (S.choice.param) it.param = S.choice.param; }
    const note = $('note').value.trim(); if (note) it.note = note;
    return it;
  }

  let previewSeq = 0;
  async function refreshPreview() {
    const c = candidate(); const box = $('preview'); $('add-error').hidden = true;
    if (!c) { box.hidden = true; box.textContent = ''; S.preview = null; S.ghost = null; S.staticTime = null; S.needs = true; return; }
    const seq = ++previewSeq;
    const r = await api('/api/preview', { item: c });
    if (seq !== previewSeq) return;
    box.hidden = false; box.textContent = '';
    if (!r.ok) { box.appendChild(el('div', { class: 'error' }, r.error)); S.preview = null; S.ghost = null; S.staticTime = null; S.needs = true; return; }
    S.preview = r; S.staticTime = null;
    box.appendChild(el('div', { id: 'preview-summary' }, summarize(c, r)));
    if (r.points.length && c.feedback === 'operator') {
      const dims = S.data.action_dims.map((d) => d.name);
      const t = el('table'); const head = el('tr'); head.appendChild(el('th', {}, 'step'));
      dims.forEach((d) => { head.appendChild(el('th', {}, d + ' exec')); head.appendChild(el('th', {}, d + ' new')); });
      t.appendChild(head);
      const rows = r.points.length <= 8 ? r.points.map((_, k) => k) : [0, 1, 2, 3, -1, r.points.length - 3, r.points.length - 2, r.points.length - 1];
      for (const k of rows) {
        const tr = el('tr');
        if (k < 0) { tr.appendChild(el('td', { colspan: String(1 + 2 * dims.length) }, '…')); t.appendChild(tr); continue; }
        const p = r.points[k], ex = r.executed[k];
        tr.appendChild(el('td', {}, String(p.step_index)));
        dims.forEach((_, j) => { tr.appendChild(el('td', {}, fmt(ex.a[j]))); tr.appendChild(el('td', {}, fmt(p.a[j]))); });
        t.appendChild(tr);
      }
      box.appendChild(t);
    }
    S.ghost = ghostPath(c, r);
    S.needs = true;
  }

  function summarize(c, r) {
    if (c.feedback === 'critique') {
      const total = r.critiques.reduce((s, x) => s + x.increment, 0);
      const ids = new Set(r.critiques.map((x) => x.point_id)).size;
      return `Critique: raises the critique scale of ${ids} predicting point(s) over ${r.critiques.length} steps (total increment ${fmt(total)}).`;
    }
    if (c.feedback === 'credit') return `Credit: adds ${r.points.length} point(s) unchanged.`;
    const op = S.data.operator_set.operators.find((o) => o.name === c.operator);
    if (op && op.kind === 'observation') {
      const st = S.data.steps, e = r.range[1];
      return `${op.label}: adds ${r.points.length} point(s), actions kept, observations recomputed against the pose reached at step ${st.step_index[e]} (${fmt(st.x[e])}, ${fmt(st.y[e])}).`;
    }
    const dims = S.data.action_dims.map((d) => d.name);
    const parts = dims.map((d, j) => {
      let sum = 0, mx = 0;
      r.points.forEach((p, k) => { const dv = p.a[j] - r.executed[k].a[j]; sum += dv; if (Math.abs(dv) > Math.abs(mx)) mx = dv; });
      return `${d} mean Δ ${fmt(sum / Math.max(r.points.length, 1))}, largest ${fmt(mx)}`;
    });
    return `${op ? op.label : c.operator}${c.param ? ' [' + c.param + ']' : ''}: adds ${r.points.length} corrected point(s); ${parts.join('; ')}. Dashed: corrected commands (timeline) and where they would lead, dead-reckoned one step each from the executed poses (map).`;
  }

  // Where the corrected commands would lead: each step integrated from the
  // executed pose over one control period, chained along the segment.
  function ghostPath(c, r) {
    if (c.feedback !== 'operator' || !r.points.length || r.points[0].a.length < 2) return null;
    const op = S.data.operator_set.operators.find((o) => o.name === c.operator);
    if (!op || op.kind !== 'action') return null;
    const st = S.data.steps, i0 = r.range[0], dt = S.data.dt_s;
    let x = st.x[i0], y = st.y[i0], th = st.theta[i0]; const out = [[x, y]];
    for (const p of r.points) { const [v, w] = p.a; x += v * Math.cos(th) * dt; y += v * Math.sin(th) * dt; th += w * dt; out.push([x, y]); }
    return out;
  }

  // ---- items ---------------------------------------------------------------
  function describe(it) {
    const seg = it.steps ? `steps ${it.steps[0]}–${it.steps[1]}` : `t ${fmt(it.time_s[0])}–${fmt(it.time_s[1])} s`;
    let what = it.feedback;
    if (it.feedback === 'operator') {
      const op = S.data.operator_set.operators.find((o) => o.name === it.operator);
      what = (op ? (op.number !== null && op.number !== undefined ? op.number + ' ' : '') + op.label : it.operator) + (it.param ? ' [' + it.param + ']' : '');
    }
    return `${seg}: ${what}${it.note ? ' — ' + it.note : ''}`;
  }

  function renderItems() {
    const ol = $('items'); ol.textContent = '';
    S.items.forEach((it, k) => {
      const li = el('li', { 'data-index': String(k) });
      if (k === S.editing) li.className = 'editing';
      const sw = el('span', { class: 'swatch' }); sw.style.background = KIND_COLORS[it.feedback]; li.appendChild(sw);
      li.appendChild(el('span', { class: 'desc' }, (k + 1) + '. ' + describe(it)));
      const edit = el('button', { type: 'button', class: 'edit' }, 'edit');
      edit.addEventListener('click', () => startEdit(k));
      const del = el('button', { type: 'button', class: 'delete' }, 'delete');
      del.addEventListener('click', () => { S.items.splice(k, 1); if (S.editing === k) cancelEdit(); else if (S.editing > k) S.editing--; changed(); });
      li.appendChild(edit); li.appendChild(del); ol.appendChild(li);
    });
    $('item-count').textContent = S.items.length ? '(' + S.items.length + ')' : '';
    $('add').textContent = S.editing >= 0 ? 'Update item ' + (S.editing + 1) : 'Add item';
    $('cancel-edit').hidden = S.editing < 0;
  }

  function startEdit(k) {
    S.editing = k; const it = S.items[k];
    setChoiceUI(it);
    if (it.range) setSelection(it.range[0], it.range[1]); else setSelection(null);
    renderItems(); S.staticMap = null; S.staticTime = null; S.needs = true;
  }

  function cancelEdit() { S.editing = -1; renderItems(); S.staticMap = null; S.staticTime = null; S.needs = true; }

  function changed() {
    S.dirty = true; renderItems(); S.staticMap = null; S.staticTime = null; S.needs = true;
    $('save-status').textContent = 'unsaved changes'; $('save-status').className = 'status';
  }

  const sendable = (it) => { const o = Object.assign({}, it); delete o.range; return o; };

  async function addItem() {
    const c = candidate(); if (!c) return;
    const next = S.items.map(sendable);
    if (S.editing >= 0) next[S.editing] = c; else next.push(c);
    const r = await api('/api/check', { teacher: teacherName(), items: next });
    if (!r.ok) { $('add-error').hidden = false; $('add-error').textContent = r.error; return; }
    c.range = [S.sel[0], S.sel[1]];
    if (S.editing >= 0) S.items[S.editing] = c; else S.items.push(c);
    S.editing = -1; $('note').value = '';
    setSelection(null); changed();
  }

  const teacherName = () => $('teacher').value.trim() || 'teacher';

  async function save(saveAs) {
    const r = await api('/api/save', { teacher: teacherName(), items: S.items.map(sendable), save_as: !!saveAs });
    const st = $('save-status');
    if (r.ok) {
      S.dirty = false; st.className = 'status good'; st.textContent = `saved ${r.items} item(s) to ${r.path}`;
      $('file-path').textContent = r.path; const b = $('file-banner'); b.hidden = true; $('file-text-box').hidden = true;
      S.data.annotation.state = 'loaded'; $('save').textContent = 'Save'; $('save-as').hidden = true;
      return;
    }
    st.className = 'status bad'; st.textContent = r.error;
    if (r.kind === 'refused' || r.kind === 'conflict') { $('save-as').hidden = false; $('save-as').textContent = 'Save as ' + S.data.annotation.save_as_path; }
  }

  // ---- setup ---------------------------------------------------------------
  function fmt(v) {
    if (v === null || v === undefined || !isFinite(v)) return '–';
    const a = Math.abs(v);
    return a !== 0 && (a < 1e-3 || a >= 1e4) ? v.toExponential(2) : (Math.round(v * 1000) / 1000).toString();
  }

  function showFile() {
    const an = S.data.annotation;
    $('file-path').textContent = an.path + ' (' + an.state + ')';
    $('teacher').value = an.teacher;
    const b = $('file-banner');
    if (an.state === 'refused') {
      b.hidden = false; b.className = 'banner refused'; b.textContent = an.message;
      if (an.text !== null && an.text !== undefined) { $('file-text-box').hidden = false; $('file-text').textContent = an.text; }
      if (!an.force) { $('save').textContent = 'Save (refused: see above)'; $('save-as').hidden = false; $('save-as').textContent = 'Save as ' + an.save_as_path; }
    } else if (an.message) {
      b.hidden = false; b.className = 'banner problem'; b.textContent = an.message;
    } else if (an.state === 'loaded') {
      b.hidden = false; b.className = 'banner ok'; b.textContent = `opened ${an.items.length} item(s) for editing`;
    }
  }

  function wire() {
    const map = $('map'), tl = $('timeline');
    const pos = (ev, c) => { const r = c.getBoundingClientRect(); return [ev.clientX - r.left, ev.clientY - r.top]; };
    map.addEventListener('pointerdown', (ev) => {
      if (ev.button !== 0) return;
      map.setPointerCapture(ev.pointerId); map.focus();
      const [px, py] = pos(ev, map); const hit = nearest(px, py);
      S.drag = hit.d <= PICK_PX ? { kind: 'select', a: hit.i, moved: false } : { kind: 'pan', x: px, y: py, moved: false };
    });
    map.addEventListener('pointermove', (ev) => {
      if (!S.drag) return;
      const [px, py] = pos(ev, map);
      if (S.drag.kind === 'select') { const hit = nearest(px, py); S.drag.moved = true; S.sel = [Math.min(S.drag.a, hit.i), Math.max(S.drag.a, hit.i)]; renderSelection(); }
      else { S.view.ox += px - S.drag.x; S.view.oy += py - S.drag.y; S.drag.x = px; S.drag.y = py; S.drag.moved = true; }
      S.needs = true;
    });
    const endMap = () => {
      const d = S.drag; S.drag = null; if (!d) return;
      if (d.kind === 'select') { if (d.moved && S.sel) setSelection(S.sel[0], S.sel[1]); else setPlayhead(d.a, true); }
      else { S.staticMap = null; S.needs = true; } // re-render at the new offset
    };
    map.addEventListener('pointerup', endMap); map.addEventListener('pointercancel', endMap);
    map.addEventListener('wheel', (ev) => {
      ev.preventDefault(); const [px, py] = pos(ev, map);
      const f = Math.exp(-ev.deltaY * 0.0015), wx = Wx(px), wy = Wy(py);
      S.view.s *= f; S.view.ox = px - S.view.s * wx; S.view.oy = py + S.view.s * wy; S.needs = true;
      clearTimeout(S.zooming); S.zooming = setTimeout(() => { S.zooming = 0; S.staticMap = null; S.needs = true; }, 150);
    }, { passive: false });
    map.addEventListener('dblclick', fitView);
    tl.addEventListener('pointerdown', (ev) => {
      if (ev.button !== 0) return; tl.setPointerCapture(ev.pointerId);
      const [px] = pos(ev, tl); const i = tlIndex(px, canvasSize(tl).w); S.drag = { kind: 'time', a: i, moved: false };
    });
    tl.addEventListener('pointermove', (ev) => {
      if (!S.drag || S.drag.kind !== 'time') return;
      const [px] = pos(ev, tl); const i = tlIndex(px, canvasSize(tl).w);
      if (i !== S.drag.a) S.drag.moved = true;
      if (S.drag.moved) { S.sel = [Math.min(S.drag.a, i), Math.max(S.drag.a, i)]; renderSelection(); S.needs = true; }
    });
    const endTl = () => { const d = S.drag; S.drag = null; if (!d || d.kind !== 'time') return; if (d.moved && S.sel) setSelection(S.sel[0], S.sel[1]); else setPlayhead(d.a, true); };
    tl.addEventListener('pointerup', endTl); tl.addEventListener('pointercancel', endTl);
    $('play').addEventListener('click', () => setPlaying(!S.playing));
    $('speed').addEventListener('change', () => { S.speed = parseFloat($('speed').value) || 1; });
    $('scrub').addEventListener('input', () => setPlayhead(parseInt($('scrub').value, 10) || 0, true));
    $('fit').addEventListener('click', fitView);
    for (const id of ['show-demos', 'show-ticks', 'show-subpolicy']) $(id).addEventListener('change', () => { S.staticMap = null; S.needs = true; });
    $('color-mode').addEventListener('change', () => setColorMode($('color-mode').value));
    $('add').addEventListener('click', addItem);
    $('cancel-edit').addEventListener('click', cancelEdit);
    $('note').addEventListener('change', () => { if (S.preview) refreshPreview(); });
    $('save').addEventListener('click', () => save(false));
    $('save-as').addEventListener('click', () => save(true));
    document.addEventListener('keydown', (ev) => {
      if (ev.target && (ev.target.tagName === 'INPUT' && ev.target.type === 'text')) return;
      if (ev.key === ' ') { ev.preventDefault(); setPlaying(!S.playing); }
      else if (ev.key === 't' || ev.key === 'T') { ev.preventDefault(); tag(); }
      else if (ev.key === 'Escape') { S.tagStart = null; $('tagstate').textContent = ''; setSelection(null); }
      else if (ev.key === 'ArrowRight') setPlayhead(S.playhead + 1, true);
      else if (ev.key === 'ArrowLeft') setPlayhead(S.playhead - 1, true);
    });
    window.addEventListener('resize', () => { S.staticMap = null; S.staticTime = null; S.needs = true; });
    window.addEventListener('beforeunload', (ev) => { if (S.dirty) { ev.preventDefault(); ev.returnValue = ''; } });
  }

  function setColorMode(mode) {
    S.colorMode = mode === 'sub_policy' ? 'sub_policy' : 'support';
    $('color-mode').value = S.colorMode;
    $('legend').hidden = S.colorMode !== 'support';
    $('sublegend').classList.toggle('active', S.colorMode === 'sub_policy');
    S.staticMap = null; S.playLayer = null; S.needs = true;
  }

  async function start() {
    const d = await api('/api/review');
    if (!d || d.status !== 200) { $('runinfo').textContent = 'could not load the review: ' + (d && d.error); return; }
    S.data = d; S.n = d.steps.t_s.length;
    const thr = { bundle: 'bundle thresholds', log: 'logged thresholds', recorded: 'recorded thresholds' }[d.support.source] || 'no support';
    const tks = d.takeovers.length ? ` · ${d.takeovers.length} takeover${d.takeovers.length > 1 ? 's' : ''}` : '';
    $('runinfo').textContent = `${d.input} · ${d.task} · episode ${d.episode} · log ${d.log_sha256.slice(0, 12)} · ${S.n} steps · ${d.policy.kind} policy · ${thr}${tks}`;
    $('takeover-key').hidden = !d.takeovers.length;
    $('trajectory-key').hidden = !d.trajectory;
    $('ball-key').hidden = !d.ball;
    $('track-key').hidden = !d.track;
    if (d.track) {
      $('track-key-text').textContent = `track ${d.track.name} (${fmt(d.track.width_m)} m wide)` +
        (d.track.inset ? `; dashed: ${fmt(d.track.inset_m)} m in, where the robot's centre stays` : '');
    }
    $('policy-note').textContent = d.policy.description;
    $('support-note').textContent = d.support.description;
    // The colour key of sub-policies (sources for DWL): one swatch each,
    // the same colours as the timeline strip and the path's sub-policy mode.
    const key = $('sublegend'); key.textContent = '';
    if (!d.sub_policies.length) { $('subpolicy-toggle').hidden = true; $('color-mode-box').hidden = true; }
    else {
      key.appendChild(el('span', { class: 'keytitle' }, (d.policy.kind === 'dwl' ? 'source' : 'sub-policy') + ':'));
      d.policy.sub_policies.forEach((sp, k) => {
        const item = el('span', { class: 'keyitem', 'data-sub-policy': sp.name });
        const sw = el('span', { class: 'keysw' }); sw.style.background = SUB_COLORS[k % SUB_COLORS.length];
        item.appendChild(sw); item.appendChild(document.createTextNode(sp.name + (sp.role && sp.role !== 'single' ? ' (' + sp.role + ')' : '')));
        key.appendChild(item);
      });
    }
    if (!d.demos.length) $('show-demos').parentElement.hidden = true;
    $('scrub').max = String(S.n - 1);
    S.items = d.annotation.items.slice();
    buildChoices(); showFile(); renderItems(); renderSelection(); wire(); setColorMode('support'); fitView(); setPlayhead(0, true);
    requestAnimationFrame(frame);
    window.lfdReview.ready = true;
  }

  // Hooks for tests and measurements (read-only views and a frame recorder).
  window.lfdReview = {
    ready: false,
    state: S,
    pointToClient(i) { const r = $('map').getBoundingClientRect(); const st = S.data.steps; return { x: r.left + X(st.x[i]), y: r.top + Y(st.y[i]) }; },
    worldToClient(x, y) { const r = $('map').getBoundingClientRect(); return { x: r.left + X(x), y: r.top + Y(y) }; },
    pickDistance(cx, cy) { const r = $('map').getBoundingClientRect(); return nearest(cx - r.left, cy - r.top).d; },
    indexToTimelineClient(i) { const c = $('timeline'), r = c.getBoundingClientRect(); return { x: r.left + tlX(i, r.width), y: r.top + r.height / 2 }; },
    perfStart() { S.perf = { intervals: [], draws: [], last: 0 }; },
    perfStop() {
      const p = S.perf; S.perf = null; if (!p) return null;
      const q = (a, f) => { if (!a.length) return null; const s = a.slice().sort((x, y) => x - y); return s[Math.min(s.length - 1, Math.floor(f * s.length))]; };
      const stats = (a) => ({ n: a.length, p50: q(a, 0.5), p95: q(a, 0.95), max: a.length ? Math.max(...a) : null, mean: a.length ? a.reduce((s, x) => s + x, 0) / a.length : null });
      return { interval_ms: stats(p.intervals), draw_ms: stats(p.draws) };
    },
  };
  start();
})();
