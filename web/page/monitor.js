// moodflow's live monitor (the web_monitor node): the avatar driven by the newest frame's channels and head pose,
// α per expression, the strongest channels, and the run's per-node statistics. The WebSocket reconnects by itself
// (every second) when the graph stops, so a page left open follows the next run on the same port and token (the
// user's token is kept across runs; a port in use moves the monitor, and then the page cannot follow). A new run
// brings its own character (its `rig` may differ): the page loads it again. For tests,
// window.moodflowMonitor has: connected, run (the run's id), runs (every run id seen), connections, state (the last
// frame's message), stats (the last statistics message), influences().
import { Avatar, drawBars, drawPairs as kv } from '/avatar.js';

const $ = (id) => document.getElementById(id);
const avatar = new Avatar($('canvas'));
const m = { connected: false, run: null, runs: [], connections: 0, state: null, stats: null, frames: 0, influences: () => avatar.influences(), grid: (nx, ny) => avatar.grid(nx, ny) };
window.moodflowMonitor = m;
let loadedRun = null;  // the run whose character is shown

const fmt = (v, d = 2) => (v === null || v === undefined ? '–' : Number(v).toFixed(d));

function onState(s) {
  m.state = s;
  m.frames++;
  if (s.channels) avatar.setChannels(s.channels.names, s.channels.values);
  if (s.head) avatar.setHead(s.head.q);
  if (s.expression) {
    drawBars($('alpha'), s.expression.names.map((n, i) => [n, s.expression.alpha[i] ?? 0]));
  }
  kv($('head'), s.head ? [['pitch', `${fmt(s.head.pitch, 1)}°`], ['yaw', `${fmt(s.head.yaw, 1)}°`], ['roll', `${fmt(s.head.roll, 1)}°`]] : [['pose', 'none']]);
  drawBars($('bars'), avatar.strongest(8));
  summary();
}

function summary() {
  const s = m.state, st = m.stats;
  kv($('summary'), [
    ['media time', s ? `${fmt(s.t)} s` : '–'],
    ['frame', s ? String(s.frame) : '–'],
    ['latency', s && s.latency_ms !== null ? `${fmt(s.latency_ms, 1)} ms` : '–'],
    ['dropped frames', st ? String(st.dropped) : '–'],
    ['pages watching', st ? String(st.monitor.clients) : '–'],
    ['messages skipped (all pages)', st ? String(st.monitor.dropped) : '–'],
  ]);
}

function onStats(st) {
  m.stats = st;
  const head = ['node', 'calls', 'compute µs', 'queue µs', 'drops', 'latency ms'];
  const rows = [head, ...st.nodes.map((n) => [n.id, n.calls, `${fmt(n.compute_us[0], 0)} / ${fmt(n.compute_us[1], 0)}`,
    `${fmt(n.wait_us[0], 0)} / ${fmt(n.wait_us[1], 0)}`, n.dropped, n.latency_ms ? `${fmt(n.latency_ms[0], 1)} / ${fmt(n.latency_ms[1], 1)}` : ''])];
  $('nodes').replaceChildren(...rows.map((r, i) => {
    const tr = document.createElement('tr');
    for (const c of r) {
      const td = document.createElement(i === 0 ? 'th' : 'td');
      td.textContent = String(c);
      tr.append(td);
    }
    return tr;
  }));
  summary();
}

function connect() {
  const token = new URLSearchParams(location.search).get('token') || '';
  const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.onopen = () => { m.connected = true; m.connections++; $('status').classList.add('on'); };
  ws.onclose = () => { m.connected = false; $('status').classList.remove('on'); setTimeout(connect, 1000); };
  ws.onmessage = (e) => {
    const msg = JSON.parse(e.data);
    if (msg.type === 'hello') {
      m.run = msg.run;
      if (!m.runs.includes(msg.run)) m.runs.push(msg.run);
      $('title').textContent = `moodflow monitor · ${msg.node}`;
      if (loadedRun !== msg.run) {
        loadedRun = msg.run;
        avatar.load(msg.model, msg.head_node).catch((err) => { $('error').textContent = String(err); });
      }
    } else if (msg.type === 'state') {
      onState(msg);
    } else if (msg.type === 'stats') {
      onStats(msg);
    }
  };
}

function frame() {
  avatar.render();
  requestAnimationFrame(frame);
}

connect();
requestAnimationFrame(frame);
