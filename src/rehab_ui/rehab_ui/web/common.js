// rehab_ui common: the state stream, clock mapping and interpolation between updates.
// window.rehab holds what the pages received and drew, so tests can read it back.
'use strict';

const rehab = {
  hello: null,          // station description (robot, exercise, commands)
  frames: [],           // the newest frames, oldest first
  supervisor: null,     // newest supervisor state
  available: {},        // command -> {ok, why}
  events: {},           // newest event of each type
  connected: false,
  offset: null,         // client seconds - server seconds, smallest seen
  drawn: null,          // what the last canvas frame drew
  history: [],          // drawn samples {wall, t, q, task}, newest last
  frameCount: 0,        // canvas frames drawn
  received: 0,          // frames received
  listeners: {},
};
window.rehab = rehab;

const MAX_FRAMES = 240;
const MAX_HISTORY = 3000;

function nowSeconds() { return performance.now() / 1000.0; }

function on(type, fn) { (rehab.listeners[type] = rehab.listeners[type] || []).push(fn); }

function emit(type, msg) {
  for (const fn of rehab.listeners[type] || []) {
    try { fn(msg); } catch (err) { console.error(type, err); }
  }
}

function handle(msg) {
  if (msg.type === 'frame') {
    const c = nowSeconds();
    const off = c - msg.wall;
    // The least delayed frame gives the best estimate of the clock offset; drift is
    // followed slowly so that a reconnect or a slept laptop re-synchronises.
    rehab.offset = rehab.offset === null ? off : Math.min(off, rehab.offset + 0.001);
    msg.recv = c;
    rehab.frames.push(msg);
    if (rehab.frames.length > MAX_FRAMES) rehab.frames.shift();
    rehab.received += 1;
    if (msg.supervisor) rehab.supervisor = msg.supervisor;
    if (msg.available) rehab.available = msg.available;
  } else if (msg.type === 'hello') {
    rehab.hello = msg;
  } else if (msg.type === 'supervisor') {
    rehab.supervisor = msg;
  } else if (msg.type === 'exercise' && rehab.hello) {
    rehab.hello.exercise = msg;
  }
  rehab.events[msg.type] = msg;
  emit(msg.type, msg);
}

function connect(role) {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  let delay = 0.5;
  function open() {
    const ws = new WebSocket(`${proto}//${location.host}/ws?role=${role}`);
    ws.onopen = () => { rehab.connected = true; delay = 0.5; rehab.offset = null; emit('link', true); };
    ws.onmessage = (ev) => {
      let msg;
      try { msg = JSON.parse(ev.data); } catch (err) { return; }
      handle(msg);
    };
    ws.onclose = () => {
      rehab.connected = false;
      emit('link', false);
      setTimeout(open, delay * 1000);
      delay = Math.min(delay * 2, 5.0);
    };
  }
  open();
}

function lerp(a, b, w) { return a + (b - a) * w; }

function lerpArray(a, b, w) {
  if (!a || !b || a.length !== b.length) return b || a || [];
  const out = new Array(a.length);
  for (let i = 0; i < a.length; i++) {
    out[i] = (a[i] === null || b[i] === null) ? b[i] : lerp(a[i], b[i], w);
  }
  return out;
}

// The robot (and target) interpolated at the render time: one update period behind the
// newest frame, so there is almost always a frame on each side.
function sample() {
  const fr = rehab.frames;
  if (!fr.length || rehab.offset === null) return null;
  const period = 1.0 / ((rehab.hello && rehab.hello.rate) || 30.0);
  const renderWall = nowSeconds() - rehab.offset - 1.5 * period;
  let a = null; let b = null;
  for (let i = fr.length - 1; i >= 0; i--) {
    if (fr[i].robot && fr[i].wall <= renderWall) { a = fr[i]; break; }
  }
  for (let i = fr.length - 1; i >= 0; i--) {
    if (fr[i].robot && fr[i].wall > renderWall) b = fr[i]; else if (b) break;
  }
  const newest = fr[fr.length - 1];
  if (!a && !b) return { frame: newest, robot: null, target: newest.target || null };
  if (!a) a = b;
  if (!b) b = a;
  const span = b.wall - a.wall;
  const w = span > 0 ? Math.min(1, Math.max(0, (renderWall - a.wall) / span)) : 1;
  const ra = a.robot; const rb = b.robot;
  const robot = {
    t: lerp(ra.t, rb.t, w), q: lerpArray(ra.q, rb.q, w), qd: lerpArray(ra.qd, rb.qd, w),
    effort: lerpArray(ra.effort, rb.effort, w),
    interaction: lerpArray(ra.interaction, rb.interaction, w),
    task: lerpArray(ra.task, rb.task, w), sensor: rb.sensor, status: rb.status,
  };
  let target = null;
  const ta = a.target; const tb = b.target;
  if (ta && tb && ta.space === tb.space) {
    target = Object.assign({}, tb, { t: lerp(ta.t, tb.t, w), q: lerpArray(ta.q, tb.q, w) });
  } else {
    target = tb || ta || null;
  }
  return { frame: newest, robot, target, wall: renderWall };
}

// Record what was drawn (tests compare it with robot_state).
function recordDrawn(s) {
  if (!s || !s.robot) return;
  rehab.drawn = { wall: s.wall, t: s.robot.t, q: s.robot.q, task: s.robot.task,
                  target: s.target ? { t: s.target.t, q: s.target.q, active: s.target.active } : null,
                  frame: rehab.frameCount };
  rehab.history.push({ wall: s.wall, t: s.robot.t, q: s.robot.q, task: s.robot.task });
  if (rehab.history.length > MAX_HISTORY) rehab.history.shift();
}

function fitCanvas(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  return { w, h, dpr };
}

const STATE_COLOURS = { ESTOP: '#ff3b3b', FAULT: '#ff3b3b', PAUSED: '#ffd23f', DONE: '#2ee66b' };

window.RehabUI = { on, connect, sample, recordDrawn, fitCanvas, nowSeconds, STATE_COLOURS };
