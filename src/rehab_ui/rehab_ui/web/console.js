// rehab_ui therapist console: state, E-STOP (button, Esc or Space), session control,
// live plots, metrics, alarms, recording, teach-in. The server enforces every rule; the
// buttons only reflect what it says is possible now.
'use strict';

(function () {
  const UI = window.RehabUI;
  const rehab = window.rehab;
  const $ = (id) => document.getElementById(id);
  rehab.estop = { clicks: [], latencies: [] };   // click -> ESTOP shown, s (read by tests)
  rehab.results = [];                            // command answers {command, status, ok, message}

  // -- the secret: from the URL fragment (#secret=...) once, then this tab's storage ------
  const fragment = new URLSearchParams(location.hash.slice(1));
  if (fragment.get('secret')) {
    sessionStorage.setItem('rehab-secret', fragment.get('secret'));
    history.replaceState(null, '', location.pathname + location.search);
  }
  $('secret').value = sessionStorage.getItem('rehab-secret') || '';
  $('secret').addEventListener('change', () => sessionStorage.setItem('rehab-secret', $('secret').value.trim()));

  function message(text, ok) {
    const m = $('message'); m.textContent = text; m.className = ok ? 'message ok' : 'message';
  }

  async function send(cmd, args) {
    const headers = { 'Content-Type': 'application/json' };
    const secret = ($('secret').value || '').trim();
    if (secret) headers.Authorization = `Bearer ${secret}`;
    let status = 0; let body = {};
    try {
      const resp = await fetch(`/api/command/${cmd}`, { method: 'POST', headers, body: JSON.stringify(args || {}),
                                                       cache: 'no-store', credentials: 'omit' });
      status = resp.status;
      body = await resp.json().catch(() => ({}));
    } catch (err) {
      body = { ok: false, message: `no answer from the station: ${err}` };
    }
    const result = { command: cmd, status, ok: !!body.ok, message: body.message || '', body };
    rehab.results.push(result);
    if (status === 401) $('secret-state').textContent = 'secret needed';
    else if (status === 403 && /secret/.test(body.message || '')) $('secret-state').textContent = 'wrong secret';
    else if (status === 200) $('secret-state').textContent = '';
    message(`${cmd}: ${body.message || status}`, result.ok);
    return result;
  }
  window.rehabSend = send;

  function estop() {
    rehab.estop.clicks.push(UI.nowSeconds());
    rehab.estop.pending = UI.nowSeconds();
    send('estop');
  }
  $('estop').addEventListener('click', estop);
  document.addEventListener('keydown', (ev) => {
    if (ev.key === 'Escape' || ev.key === ' ' || ev.code === 'Space') {
      if (ev.target && ev.target.tagName === 'INPUT' && ev.key === ' ') return;   // typing a label
      ev.preventDefault(); estop();
    }
  });

  const actions = {
    start: () => ({ mode: Number($('mode-select').value), ...($('subject-id').value.trim() ? { subject_id: $('subject-id').value.trim() } : {}) }),
    set_mode: () => ({ mode: Number($('mode-select').value) }),
    set_level: () => ({ level: Number($('level-select').value) }),
    set_patient: () => ({ profile: $('patient-select').value }),
    teach_point: () => ({ label: $('teach-label').value.trim() }),
    save_path: () => ({ name: $('path-name').value.trim() }),
    load_path: () => ({ name: $('path-select').value }),
  };
  for (const btn of document.querySelectorAll('button[data-cmd]')) {
    btn.addEventListener('click', () => {
      const cmd = btn.dataset.cmd;
      send(cmd, actions[cmd] ? actions[cmd]() : {});
    });
  }

  // -- state ---------------------------------------------------------------------------------
  function showSupervisor(sup) {
    if (!sup) return;
    const st = $('state'); st.textContent = sup.name; st.className = `state s-${sup.name}`;
    $('mode').textContent = sup.mode_name; $('trial').textContent = sup.trial;
    $('subject').textContent = sup.subject_id || '–';
    $('reason').textContent = sup.reason || '';
    if ((sup.name === 'ESTOP' || sup.name === 'FAULT') && rehab.estop.pending !== undefined && rehab.estop.pending !== null) {
      rehab.estop.latencies.push(UI.nowSeconds() - rehab.estop.pending);
      rehab.estop.pending = null;
    }
  }
  UI.on('supervisor', showSupervisor);
  UI.on('link', (up) => { const l = $('link'); l.textContent = up ? 'live' : 'reconnecting'; l.className = up ? 'link-state up' : 'link-state'; });

  function showAvailable(av) {
    for (const btn of document.querySelectorAll('button[data-cmd]')) {
      const a = av[btn.dataset.cmd];
      btn.disabled = !!a && !a.ok;
      btn.title = a && !a.ok ? a.why : '';
    }
  }

  UI.on('hello', (h) => {
    if (!h.robot) return;
    $('robot').textContent = h.robot.name;
    const levels = (h.station && h.station.levels) || [];
    const ls = $('level-select'); ls.innerHTML = '';
    for (const lv of levels) { const o = document.createElement('option'); o.value = lv.number; o.textContent = `${lv.number} ${lv.name}`; ls.appendChild(o); }
    const ps = $('patient-select'); ps.innerHTML = '';
    for (const p of (h.station && h.station.profiles) || []) { const o = document.createElement('option'); o.value = p; o.textContent = p; ps.appendChild(o); }
    $('plot-window').textContent = `(${h.station ? h.station.plot_window : 20} s)`;
    if (h.station && h.station.subject_id && !$('subject-id').value) $('subject-id').value = h.station.subject_id;
    showExercise(h.exercise || {});
    showTeach({ points: h.teach || [] });
    refreshPaths();
  });

  function showExercise(ex) {
    if (!ex || !ex.kind) { $('exercise').textContent = '–'; return; }
    const bits = [ex.kind];
    if (ex.speed !== undefined && ex.kind === 'waypoints') bits.push(`speed ${ex.speed} rad/s`);
    if (ex.completion_time !== undefined && ex.kind === 'sinusoid') bits.push(`T_c ${ex.completion_time} s`);
    $('exercise').textContent = bits.join(', ');
  }
  UI.on('exercise', showExercise);

  UI.on('controller', (c) => {
    const levels = c.levels || [];
    if (levels.length && !$('level-select').options.length) {
      for (const lv of levels) { const o = document.createElement('option'); o.value = lv.number; o.textContent = `${lv.number} ${lv.name}`; $('level-select').appendChild(o); }
    }
  });

  UI.on('metrics', (m) => {
    const body = $('metrics').tBodies[0]; body.innerHTML = '';
    for (const v of m.values.slice(0, 40)) {
      const tr = document.createElement('tr'); if (v.key) tr.className = 'key';
      const n = document.createElement('td'); n.textContent = v.name;
      const x = document.createElement('td'); x.className = 'v';
      x.textContent = v.value === null ? '–' : (Math.abs(v.value) >= 100 ? v.value.toFixed(1) : v.value.toPrecision(4));
      const u = document.createElement('td'); u.textContent = v.unit || '';
      tr.append(n, x, u); body.appendChild(tr);
    }
  });

  UI.on('alarms', (m) => {
    const ul = $('alarms'); ul.innerHTML = '';
    if (!m.alarms.length) { const li = document.createElement('li'); li.textContent = 'none'; ul.appendChild(li); }
    for (const a of m.alarms) { const li = document.createElement('li'); li.className = a.level; li.textContent = `${a.level} ${a.name}: ${a.message}`; ul.appendChild(li); }
  });

  UI.on('recorder', (r) => {
    const size = r.bytes === null || r.bytes === undefined ? '' : `${(r.bytes / 1048576).toFixed(2)} MiB, `;
    $('recording').textContent = r.received === undefined ? r.state
      : `${r.state}: ${size}${r.written} messages written, ${r.lost} lost`;
    const link = $('report-link'); link.style.visibility = r.report ? 'visible' : 'hidden';
  });

  UI.on('audit', (a) => {
    const li = document.createElement('li'); li.className = a.outcome;
    li.textContent = `${a.time.slice(11, 23)} ${a.action} ${a.status} ${a.outcome}: ${a.message}`;
    const ol = $('audit'); ol.insertBefore(li, ol.firstChild);
    while (ol.children.length > 50) ol.removeChild(ol.lastChild);
  });

  function showTeach(m) {
    const ol = $('teach-points'); ol.innerHTML = '';
    for (const p of m.points || []) {
      const li = document.createElement('li');
      li.textContent = `${p.label ? p.label + ': ' : ''}${p.position.map((v) => (v * 180 / Math.PI).toFixed(1) + '°').join('  ')}`;
      const del = document.createElement('button'); del.textContent = 'delete';
      del.addEventListener('click', () => send('teach_delete', { index: p.index }));
      li.appendChild(del); ol.appendChild(li);
    }
    if (m.paths) showPaths(m.paths);
  }
  UI.on('teach', showTeach);

  function showPaths(paths) {
    const sel = $('path-select'); const keep = sel.value; sel.innerHTML = '';
    for (const p of paths) { const o = document.createElement('option'); o.value = p; o.textContent = p; sel.appendChild(o); }
    if (paths.includes(keep)) sel.value = keep;
  }
  async function refreshPaths() {
    try { const r = await fetch('/api/paths', { cache: 'no-store' }); showPaths((await r.json()).paths || []); } catch (err) { /* offline */ }
  }

  // -- live plots: target and position per joint, effort, interaction ------------------------
  const trace = [];   // {t, q, target, effort, interaction}
  let lastSeq = -1;
  UI.on('frame', (f) => {
    if (f.supervisor) showSupervisor(f.supervisor);
    if (f.available) showAvailable(f.available);
    if (!f.robot || f.seq === lastSeq) return;
    lastSeq = f.seq;
    trace.push({ t: f.robot.t, q: f.robot.q, target: f.target && f.target.space === 0 ? f.target.q : null,
                 effort: f.robot.effort, interaction: f.robot.interaction });
    const win = (rehab.hello && rehab.hello.station && rehab.hello.station.plot_window) || 20;
    while (trace.length && trace[0].t < f.robot.t - win) trace.shift();
    if (trace.length > 4000) trace.shift();
  });

  const PALETTE = ['#3aa0ff', '#ff5fa2', '#ffd23f', '#b07aff', '#5fffe0', '#ff9f43'];
  function plot(canvas, key, withTarget) {
    const { w, h } = UI.fitCanvas(canvas);
    const ctx = canvas.getContext('2d');
    ctx.fillStyle = '#070a14'; ctx.fillRect(0, 0, w, h);
    if (trace.length < 2) return;
    const n = trace[trace.length - 1][key].length;
    let lo = Infinity; let hi = -Infinity;
    for (const s of trace) {
      for (const v of s[key]) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
      if (withTarget && s.target) for (const v of s.target) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    }
    if (!(hi > lo)) { hi = lo + 1; lo -= 1; }
    const pad = (hi - lo) * 0.1; lo -= pad; hi += pad;
    const t1 = trace[trace.length - 1].t; const t0 = trace[0].t;
    const X = (t) => (t - t0) / Math.max(1e-6, t1 - t0) * (w - 60) + 50;
    const Y = (v) => h - 10 - (v - lo) / (hi - lo) * (h - 20);
    ctx.fillStyle = '#9aa6c8'; ctx.font = `${Math.round(h * 0.07) + 8}px sans-serif`;
    ctx.fillText(hi.toPrecision(3), 2, 16); ctx.fillText(lo.toPrecision(3), 2, h - 4);
    for (let j = 0; j < n; j++) {
      if (withTarget) {
        ctx.strokeStyle = '#2ee66b'; ctx.lineWidth = 2; ctx.setLineDash([6, 4]); ctx.beginPath();
        let started = false;
        for (const s of trace) {
          if (!s.target || s.target[j] === undefined || s.target[j] === null) continue;
          if (!started) { ctx.moveTo(X(s.t), Y(s.target[j])); started = true; } else ctx.lineTo(X(s.t), Y(s.target[j]));
        }
        ctx.stroke(); ctx.setLineDash([]);
      }
      ctx.strokeStyle = PALETTE[j % PALETTE.length]; ctx.lineWidth = 2; ctx.beginPath();
      trace.forEach((s, k) => { const v = s[key][j]; if (v === null) return; if (k) ctx.lineTo(X(s.t), Y(v)); else ctx.moveTo(X(s.t), Y(v)); });
      ctx.stroke();
    }
  }

  function drawPlots() {
    plot($('plot-position'), 'q', true);
    plot($('plot-effort'), 'effort', false);
    plot($('plot-interaction'), 'interaction', false);
    rehab.frameCount += 1;
    requestAnimationFrame(drawPlots);
  }

  UI.connect('console');
  requestAnimationFrame(drawPlots);
})();
