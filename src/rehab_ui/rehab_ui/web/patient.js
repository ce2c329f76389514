// rehab_ui patient display: one canvas view per robot, drawn at the browser's frame rate
// with interpolation between the server's updates. Nothing here needs reading to play:
// blue is you, green is where to go, white is the path.
'use strict';

(function () {
  const UI = window.RehabUI;
  const rehab = window.rehab;
  const canvas = document.getElementById('display');
  const ctx = canvas.getContext('2d');
  const C = { bg: '#0b1020', you: '#3aa0ff', goal: '#2ee66b', path: '#f2f5ff', dim: '#46507a',
              index: '#2ee66b', middle: '#ffd23f', both: '#3aa0ff', thigh: '#ff5fa2',
              shank: '#3aa0ff', foot: '#ffd23f', ghost: 'rgba(242,245,255,0.45)',
              bad: '#ff3b3b', text: '#f2f5ff' };

  // Finger game state: notes seen (first drawn before their time), results drawn.
  rehab.notesSeen = {};     // id -> {time, firstT, lane}
  rehab.feedback = {};      // id -> 'hit' | 'miss' as drawn
  const flashes = [];       // {lane, hit, until}
  let notes = { t: 0, lookahead: 3.0, notes: [] };
  let score = { hits: 0, judged: 0, rate: null };
  const targetTrail = [];   // recent target task/hand points (desired path)
  const handTrail = [];     // recent hand points (actual path)

  UI.on('notes', (m) => { notes = m; });
  UI.on('note_result', (m) => {
    score = { hits: m.hits, judged: m.judged, rate: m.success_rate };
    flashes.push({ lane: m.lane, hit: m.hit, id: m.id, until: UI.nowSeconds() + 0.9 });
  });

  function deg(x) { return x * 180 / Math.PI; }

  function joint(hello, name) {
    return hello.robot.joints.find((j) => j.name === name);
  }

  function line(x0, y0, x1, y1, colour, width) {
    ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.lineCap = 'round';
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
  }

  function ball(x, y, r, colour) {
    ctx.fillStyle = colour; ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill();
  }

  function ring(x, y, r, colour, width) {
    ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.stroke();
  }

  function text(str, x, y, size, colour, align) {
    ctx.fillStyle = colour || C.text; ctx.font = `bold ${size}px sans-serif`;
    ctx.textAlign = align || 'left'; ctx.textBaseline = 'middle'; ctx.fillText(str, x, y);
  }

  // A gauge per joint: range, actual (blue) and target (green) marks.
  function gauges(hello, s, x, y, w, h) {
    const joints = hello.robot.joints;
    const rowH = Math.min(h / joints.length, 46);
    joints.forEach((j, i) => {
      const yy = y + i * rowH + rowH / 2;
      const span = j.upper - j.lower || 1;
      const px = (v) => x + ((v - j.lower) / span) * w;
      line(x, yy, x + w, yy, C.dim, rowH * 0.35);
      if (s.target && s.target.space === 0 && s.target.q[i] !== undefined && s.target.q[i] !== null) {
        line(px(s.target.q[i]), yy - rowH * 0.35, px(s.target.q[i]), yy + rowH * 0.35, C.goal, 6);
      }
      if (s.robot.q[i] !== null) ball(px(s.robot.q[i]), yy, rowH * 0.22, C.you);
    });
  }

  // ---------------------------------------------------------------- elbow (seed 000 Fig. 5)
  const elbowTrace = [];
  function drawElbow(hello, s, w, h) {
    const L = Math.min(w * 0.22, h * 0.32);
    const ex = w * 0.28; const ey = h * 0.42;
    const lim = hello.robot.joints[0];
    // range of motion
    ctx.fillStyle = 'rgba(70,80,122,0.35)';
    ctx.beginPath(); ctx.moveTo(ex, ey);
    ctx.arc(ex, ey, L * 1.05, Math.PI / 2 - lim.upper, Math.PI / 2 - lim.lower, false);
    ctx.closePath(); ctx.fill();
    line(ex, ey - L * 0.9, ex, ey, C.dim, L * 0.16);               // upper arm
    const tip = (q) => [ex + L * Math.sin(q), ey + L * Math.cos(q)];
    if (s.target && s.target.q.length) {
      const [gx, gy] = tip(s.target.q[0]);
      line(ex, ey, gx, gy, 'rgba(46,230,107,0.55)', L * 0.14);     // where to be
      ball(gx, gy, L * 0.11, C.goal);
    }
    const [ax, ay] = tip(s.robot.q[0]);
    line(ex, ey, ax, ay, C.you, L * 0.11);                        // the forearm
    ball(ax, ay, L * 0.08, C.you);
    ball(ex, ey, L * 0.06, C.path);
    // trajectory and measured angle over the last 10 s (the seed GUI's plot)
    const t = s.robot.t;
    elbowTrace.push([t, s.robot.q[0], s.target && s.target.q.length ? s.target.q[0] : null]);
    while (elbowTrace.length && elbowTrace[0][0] < t - 10) elbowTrace.shift();
    const px = w * 0.55; const pw = w * 0.41; const py = h * 0.1; const ph = h * 0.55;
    ctx.strokeStyle = C.dim; ctx.lineWidth = 2; ctx.strokeRect(px, py, pw, ph);
    const X = (tt) => px + pw * (1 - (t - tt) / 10);
    const Y = (q) => py + ph * (1 - (q - lim.lower) / (lim.upper - lim.lower));
    for (const [k, colour, width] of [[2, C.goal, 5], [1, C.you, 4]]) {
      ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath();
      let started = false;
      for (const p of elbowTrace) {
        if (p[k] === null) continue;
        if (!started) { ctx.moveTo(X(p[0]), Y(p[k])); started = true; } else ctx.lineTo(X(p[0]), Y(p[k]));
      }
      ctx.stroke();
    }
    text(`${deg(s.robot.q[0]).toFixed(0)}°`, px + pw, py + ph + h * 0.06, h * 0.07, C.you, 'right');
    // measured force (load cell) as a bar
    const f = (s.robot.sensor && s.robot.sensor.length) ? s.robot.sensor[0] : 0;
    const fx = px; const fy = h * 0.86; const fw = pw;
    line(fx, fy, fx + fw, fy, C.dim, h * 0.035);
    const fmax = 10.0;
    const fv = Math.max(-1, Math.min(1, (f || 0) / fmax));
    line(fx + fw / 2, fy, fx + fw / 2 + fv * fw / 2, fy, C.middle, h * 0.035);
    line(fx + fw / 2, fy - h * 0.03, fx + fw / 2, fy + h * 0.03, C.path, 3);
  }

  // -------------------------------------------------------- rehabroby (seed 002 Fig. 4.4)
  function armPoints(hello, q, ox, oy, L1, L2) {
    const names = hello.robot.joints.map((j) => j.name);
    const i2 = names.indexOf('shoulder_flexion'); const i4 = names.indexOf('elbow');
    const s2 = joint(hello, 'shoulder_flexion').flexion_sign;
    const s4 = joint(hello, 'elbow').flexion_sign;
    const a1 = s2 * q[i2]; const a2 = a1 + s4 * q[i4];
    const ex = ox + L1 * Math.sin(a1); const ey = oy + L1 * Math.cos(a1);
    return [ex, ey, ex + L2 * Math.sin(a2), ey + L2 * Math.cos(a2)];
  }

  function drawRehabroby(hello, s, w, h) {
    const len = hello.robot.lengths;
    const scale = Math.min(w * 0.5, h * 0.8) / (len.upper_arm + len.forearm) * 0.8;
    const L1 = len.upper_arm * scale; const L2 = len.forearm * scale;
    const ox = w * 0.3; const oy = h * 0.22;
    // limits of the task: where the hand can be with the elbow's range of motion
    const el = joint(hello, 'elbow');
    ctx.fillStyle = 'rgba(70,80,122,0.3)';
    const [ex0, ey0] = armPoints(hello, s.robot.q, ox, oy, L1, L2);
    ctx.beginPath(); ctx.moveTo(ex0, ey0);
    const steps = 24;
    for (let k = 0; k <= steps; k++) {
      const q = s.robot.q.slice();
      q[hello.robot.joints.indexOf(el)] = el.lower + (el.upper - el.lower) * k / steps;
      const p = armPoints(hello, q, ox, oy, L1, L2);
      ctx.lineTo(p[2], p[3]);
    }
    ctx.closePath(); ctx.fill();
    // desired trajectory (white line): the target hand's recent path
    if (s.target && s.target.space === 0 && s.target.q.length === s.robot.q.length) {
      const g = armPoints(hello, s.target.q, ox, oy, L1, L2);
      targetTrail.push([s.target.t, g[2], g[3]]);
    }
    while (targetTrail.length && targetTrail[0][0] < s.robot.t - 12) targetTrail.shift();
    ctx.strokeStyle = C.path; ctx.lineWidth = 4; ctx.beginPath();
    targetTrail.forEach((p, k) => (k ? ctx.lineTo(p[1], p[2]) : ctx.moveTo(p[1], p[2])));
    ctx.stroke();
    const [ex, ey, hx, hy] = armPoints(hello, s.robot.q, ox, oy, L1, L2);
    line(ox, oy, ex, ey, C.dim, 16); line(ex, ey, hx, hy, C.dim, 14);
    ball(ox, oy, 12, C.path);
    if (targetTrail.length) {
      const last = targetTrail[targetTrail.length - 1];
      ball(last[1], last[2], 26, C.goal);                          // desired position
    }
    ball(hx, hy, 20, C.you);                                        // actual position
    gauges(hello, s, w * 0.64, h * 0.12, w * 0.32, h * 0.76);
  }

  // --------------------------------------------------------- finger (seed 003 Fig. 2.12)
  function drawFinger(hello, s, w, h) {
    const t = s.robot.t;
    const laneW = Math.min(w * 0.22, 260);
    const x0 = w / 2 - laneW; const top = h * 0.05;
    const hitY = h * 0.78; const restY = h * 0.95;
    const look = Math.max(notes.lookahead || 3.0, 2.0);
    const yOf = (tn) => hitY - (tn - t) / look * (hitY - top);
    // lanes and the hit line
    ctx.fillStyle = '#10183a'; ctx.fillRect(x0, top, 2 * laneW, restY - top);
    line(x0 + laneW, top, x0 + laneW, restY, C.dim, 2);
    line(x0, hitY, x0 + 2 * laneW, hitY, C.path, 5);
    const laneX = [x0 + laneW / 2, x0 + 1.5 * laneW];
    const colours = [C.index, C.middle, C.both];
    ring(laneX[0], hitY, laneW * 0.22, C.index, 6);
    ring(laneX[1], hitY, laneW * 0.22, C.middle, 6);
    // notes streaming down towards the hit line
    const upcoming = [null, null];
    for (const n of notes.notes || []) {
      const y = yOf(n.time);
      if (y < top - 40 || y > restY + 40) continue;
      if (!(n.id in rehab.notesSeen) && y >= top) {
        rehab.notesSeen[n.id] = { time: n.time, firstT: t, lane: n.lane };
      }
      const xs = n.lane === 2 ? [x0 + laneW] : [laneX[n.lane]];
      const gw = n.lane === 2 ? laneW * 1.6 : laneW * 0.7;
      const hold = Math.max(0, n.hold || 0) / look * (hitY - top);
      for (const x of xs) {
        ctx.fillStyle = n.blocked ? '#8a93b8' : colours[n.lane];
        ctx.fillRect(x - gw / 2, y - 18 - hold, gw, 36 + hold);
        if (n.blocked) { ctx.strokeStyle = C.path; ctx.lineWidth = 3; ctx.strokeRect(x - gw / 2, y - 18 - hold, gw, 36 + hold); }
      }
      for (const f of [0, 1]) {
        if ((n.lane === f || n.lane === 2) && n.time >= t - 0.3 && (upcoming[f] === null || n.time < upcoming[f].time)) upcoming[f] = n;
      }
    }
    // one dark ball per finger: on the target circle when the finger reaches the note's flexion
    for (const f of [0, 1]) {
      const x = s.robot.q[f] || 0;
      const ref = upcoming[f] ? upcoming[f].target : 0.06;
      const k = Math.max(-0.2, Math.min(1.6, x / (ref || 0.06)));
      const y = restY - k * (restY - hitY);
      ball(laneX[f], y, laneW * 0.17, '#05070f');
      ring(laneX[f], y, laneW * 0.17, colours[f], 4);
    }
    // hit / miss feedback as the metrics node judged it
    const now = UI.nowSeconds();
    for (let i = flashes.length - 1; i >= 0; i--) {
      const fl = flashes[i];
      if (now > fl.until) { flashes.splice(i, 1); continue; }
      rehab.feedback[fl.id] = fl.hit ? 'hit' : 'miss';
      const xs = fl.lane === 2 ? laneX : [laneX[fl.lane]];
      const a = (fl.until - now) / 0.9;
      for (const x of xs) {
        if (fl.hit) {
          ring(x, hitY, laneW * (0.25 + 0.3 * (1 - a)), `rgba(46,230,107,${a})`, 10);
        } else {
          const r = laneW * 0.25;
          line(x - r, hitY - r, x + r, hitY + r, `rgba(255,59,59,${a})`, 10);
          line(x - r, hitY + r, x + r, hitY - r, `rgba(255,59,59,${a})`, 10);
        }
      }
    }
    // score and running success rate (a ring that fills)
    text(`★ ${score.hits}`, w * 0.05, h * 0.1, h * 0.08, C.middle);
    const rate = score.rate === null || score.rate === undefined ? 0 : score.rate;
    const rx = w * 0.88; const ry = h * 0.15; const rr = h * 0.08;
    ring(rx, ry, rr, C.dim, 14);
    ctx.strokeStyle = C.goal; ctx.lineWidth = 14; ctx.beginPath();
    ctx.arc(rx, ry, rr, -Math.PI / 2, -Math.PI / 2 + 2 * Math.PI * rate); ctx.stroke();
    text(`${Math.round(rate * 100)}%`, rx, ry, h * 0.045, C.text, 'center');
  }

  // ---------------------------------------- planar_arm / parallel4 centre-out (seed 003 ch. 5)
  function drawReach(hello, s, w, h) {
    const ex = (hello.exercise || {});
    const targets = ex.targets || [];
    const hand = s.robot.task && s.robot.task.length >= 2 ? s.robot.task : null;
    const goal = s.target && s.target.space === 1 && s.target.q.length >= 2 ? s.target.q : null;
    const pts = targets.concat(hand ? [hand] : [], goal ? [goal] : []);
    if (!pts.length) return;
    let cx = 0; let cy = 0;
    if (ex.home && ex.home.length >= 2) { cx = ex.home[0]; cy = ex.home[1]; } else {
      cx = pts.reduce((a, p) => a + p[0], 0) / pts.length; cy = pts.reduce((a, p) => a + p[1], 0) / pts.length;
    }
    const span = Math.max(0.1, (ex.radius || 0.15) * 1.5);
    const scale = Math.min(w, h) * 0.45 / span;
    const X = (x) => w / 2 + (x - cx) * scale; const Y = (y) => h / 2 - (y - cy) * scale;
    if (hello.robot.name === 'planar_arm' && hello.robot.lengths.upper_arm) {
      // the arm itself, faint (shoulder at the task origin)
      const q = s.robot.q; const L1 = hello.robot.lengths.upper_arm; const L2 = hello.robot.lengths.forearm;
      const e = [L1 * Math.cos(q[0]), L1 * Math.sin(q[0])];
      const hnd = [e[0] + L2 * Math.cos(q[0] + q[1]), e[1] + L2 * Math.sin(q[0] + q[1])];
      line(X(0), Y(0), X(e[0]), Y(e[1]), '#2a3358', 22); line(X(e[0]), Y(e[1]), X(hnd[0]), Y(hnd[1]), '#2a3358', 18);
    }
    ring(X(cx), Y(cy), 0.012 * scale + 10, C.path, 4);                   // home
    for (const p of targets) {
      const current = goal && Math.hypot(goal[0] - p[0], goal[1] - p[1]) < 1e-3;
      if (current) ball(X(p[0]), Y(p[1]), 0.015 * scale + 14, C.goal); else ring(X(p[0]), Y(p[1]), 0.015 * scale + 14, C.dim, 5);
    }
    if (goal) {
      targetTrail.push([s.target.t, goal[0], goal[1]]);
      ring(X(goal[0]), Y(goal[1]), 0.015 * scale + 20, C.goal, 4);
    }
    while (targetTrail.length && targetTrail[0][0] < s.robot.t - 2) targetTrail.shift();
    ctx.setLineDash([12, 10]); ctx.strokeStyle = C.path; ctx.lineWidth = 3; ctx.beginPath();
    targetTrail.forEach((p, k) => (k ? ctx.lineTo(X(p[1]), Y(p[2])) : ctx.moveTo(X(p[1]), Y(p[2]))));
    ctx.stroke(); ctx.setLineDash([]);
    if (hand) {
      handTrail.push([s.robot.t, hand[0], hand[1]]);
      while (handTrail.length && handTrail[0][0] < s.robot.t - 3) handTrail.shift();
      ctx.strokeStyle = 'rgba(58,160,255,0.6)'; ctx.lineWidth = 5; ctx.beginPath();
      handTrail.forEach((p, k) => (k ? ctx.lineTo(X(p[1]), Y(p[2])) : ctx.moveTo(X(p[1]), Y(p[2]))));
      ctx.stroke();
      ball(X(hand[0]), Y(hand[1]), 16, C.you);
      if (s.robot.task.length >= 4) {                                    // parallel4: yaw and height
        const yaw = s.robot.task[3];
        line(X(hand[0]), Y(hand[1]), X(hand[0]) + 40 * Math.cos(yaw), Y(hand[1]) - 40 * Math.sin(yaw), C.path, 4);
        const zx = w * 0.93; const z0 = h * 0.15; const z1 = h * 0.85;
        line(zx, z0, zx, z1, C.dim, 18);
        const zs = Math.max(0, Math.min(1, (s.robot.task[2] + 0.3) / 0.6));
        ball(zx, z1 - zs * (z1 - z0), 14, C.you);
        if (s.target && s.target.space === 1 && s.target.q.length >= 3) {
          const zt = Math.max(0, Math.min(1, (s.target.q[2] + 0.3) / 0.6));
          line(zx - 22, z1 - zt * (z1 - z0), zx + 22, z1 - zt * (z1 - z0), C.goal, 6);
        }
      }
    } else {
      gauges(hello, s, w * 0.1, h * 0.2, w * 0.8, h * 0.6);
    }
  }

  // -------------------------------------------------- lower limb virtual leg (seed 004 Fig. 8)
  function legPoints(q, hx, hy, Lt, Ls, Lf) {
    const a1 = q[0]; const a2 = a1 - q[1]; const a3 = a2 + Math.PI / 2 - q[2];
    const k = [hx + Lt * Math.cos(a1), hy - Lt * Math.sin(a1)];
    const an = [k[0] + Ls * Math.cos(a2), k[1] - Ls * Math.sin(a2)];
    const toe = [an[0] + Lf * Math.cos(a3), an[1] - Lf * Math.sin(a3)];
    return { hip: [hx, hy], knee: k, ankle: an, toe };
  }

  function triangle(p0, p1, width, fill, stroke) {
    const dx = p1[0] - p0[0]; const dy = p1[1] - p0[1]; const n = Math.hypot(dx, dy) || 1;
    const ux = -dy / n * width; const uy = dx / n * width;
    ctx.beginPath(); ctx.moveTo(p0[0] + ux, p0[1] + uy); ctx.lineTo(p0[0] - ux, p0[1] - uy);
    ctx.lineTo(p1[0], p1[1]); ctx.closePath();
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 4; ctx.stroke(); }
  }

  function drawLeg(hello, s, w, h) {
    const len = hello.robot.lengths;
    const scale = Math.min(w * 0.5, h * 0.75) / (len.thigh + len.shank);
    const Lt = len.thigh * scale; const Ls = len.shank * scale; const Lf = len.foot * scale * 1.6;
    const hx = w * 0.3; const hy = h * 0.38;
    ctx.fillStyle = '#2a3358'; ctx.fillRect(hx - Lt * 0.9, hy + 14, Lt * 1.0, 24);   // the seat
    ctx.fillRect(hx - Lt * 0.9, hy - Lt * 1.1, 24, Lt * 1.1 + 38);                // backrest
    if (s.target && s.target.space === 0 && s.target.q.length === 3) {             // ghost leg
      const g = legPoints(s.target.q, hx, hy, Lt, Ls, Lf);
      triangle(g.hip, g.knee, Lt * 0.12, null, C.ghost);
      triangle(g.knee, g.ankle, Ls * 0.1, null, C.ghost);
      triangle(g.ankle, g.toe, Lf * 0.3, null, C.ghost);
    }
    const p = legPoints(s.robot.q, hx, hy, Lt, Ls, Lf);
    triangle(p.hip, p.knee, Lt * 0.12, C.thigh);
    triangle(p.knee, p.ankle, Ls * 0.1, C.shank);
    triangle(p.ankle, p.toe, Lf * 0.3, C.foot);
    ball(hx, hy, 10, C.path); ball(p.knee[0], p.knee[1], 8, C.path); ball(p.ankle[0], p.ankle[1], 7, C.path);
    // joint angles and torques, live
    hello.robot.joints.forEach((j, i) => {
      const y = h * (0.25 + 0.16 * i);
      text(`${deg(s.robot.q[i] || 0).toFixed(0)}°`, w * 0.8, y, h * 0.06, C.text, 'right');
      text(`${(s.robot.effort[i] || 0).toFixed(1)} N·m`, w * 0.97, y, h * 0.035, '#9aa6c8', 'right');
    });
  }

  function drawGeneric(hello, s, w, h) { gauges(hello, s, w * 0.1, h * 0.15, w * 0.8, h * 0.7); }

  const VIEWS = { elbow: drawElbow, rehabroby: drawRehabroby, finger: drawFinger,
                  reach: drawReach, leg: drawLeg, generic: drawGeneric };

  // Overlays: a stop the patient understands without reading.
  function overlay(w, h, sup, stale) {
    const name = sup ? sup.name : null;
    if (name === 'ESTOP' || name === 'FAULT') {
      ctx.strokeStyle = C.bad; ctx.lineWidth = 28; ctx.strokeRect(14, 14, w - 28, h - 28);
      const r = Math.min(w, h) * 0.12; const cx = w / 2; const cy = h / 2;
      ctx.fillStyle = C.bad; ctx.beginPath();
      for (let k = 0; k < 8; k++) {
        const a = Math.PI / 8 + k * Math.PI / 4;
        ctx[k ? 'lineTo' : 'moveTo'](cx + r * Math.cos(a), cy + r * Math.sin(a));
      }
      ctx.closePath(); ctx.fill();
      line(cx - r * 0.5, cy, cx + r * 0.5, cy, '#fff', r * 0.22);
    } else if (name === 'PAUSED') {
      const r = Math.min(w, h) * 0.08;
      ctx.fillStyle = 'rgba(255,210,63,0.85)';
      ctx.fillRect(w / 2 - r, h * 0.08, r * 0.7, r * 2); ctx.fillRect(w / 2 + r * 0.3, h * 0.08, r * 0.7, r * 2);
    } else if (name === 'DONE') {
      const r = Math.min(w, h) * 0.08;
      ctx.strokeStyle = C.goal; ctx.lineWidth = r * 0.3; ctx.lineCap = 'round'; ctx.beginPath();
      ctx.moveTo(w / 2 - r, h * 0.12); ctx.lineTo(w / 2 - r * 0.2, h * 0.12 + r * 0.8);
      ctx.lineTo(w / 2 + r * 1.2, h * 0.12 - r * 0.6); ctx.stroke();
    }
    if (stale || !rehab.connected) {
      ctx.fillStyle = 'rgba(11,16,32,0.7)'; ctx.fillRect(0, 0, w, h);
      ring(w / 2, h / 2, Math.min(w, h) * 0.1, C.dim, 16);
    }
  }

  function draw() {
    const { w, h } = UI.fitCanvas(canvas);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = C.bg; ctx.fillRect(0, 0, w, h);
    const hello = rehab.hello;
    const s = UI.sample();
    if (hello && hello.robot && s && s.robot) {
      const view = VIEWS[hello.robot.view] || drawGeneric;
      view(hello, s, w, h);
      UI.recordDrawn(s);
    }
    overlay(w, h, rehab.supervisor, s && s.frame && s.frame.stale);
    rehab.frameCount += 1;
    requestAnimationFrame(draw);
  }

  function fullscreen() {
    if (!document.fullscreenElement && document.documentElement.requestFullscreen) {
      document.documentElement.requestFullscreen().catch(() => {});
    }
  }
  document.addEventListener('dblclick', fullscreen);
  document.addEventListener('keydown', (ev) => { if (ev.key === 'f' || ev.key === 'F') fullscreen(); });

  UI.connect('patient');
  requestAnimationFrame(draw);
})();
