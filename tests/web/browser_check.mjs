// The viewer and the live monitor in a real browser: Debian's Chromium, headless (WebGL on SwiftShader), driven by
// puppeteer-core (web/node_modules, scripts/setup-tools.sh). Called by tests/web/web_test.sh.
//
//   node browser_check.mjs view URL CSV SHOTS     moodflow view's page for an animation and the CSV of the same run
//   node browser_check.mjs monitor URL SHOTS      web_monitor's page through a run, a restart and the next run
//
// Prints what it measured; exits 1 with "FAIL: ..." lines when a check does not hold.
import { createRequire } from 'node:module';
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';

const require = createRequire(new URL('../../web/package.json', import.meta.url));
const puppeteer = require('puppeteer-core');

const failures = [];
const fail = (m) => { failures.push(m); console.log(`FAIL: ${m}`); };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function chromium() {
  for (const p of ['/usr/lib/chromium/chromium', '/usr/bin/chromium']) if (fs.existsSync(p)) return p;
  throw new Error('chromium not found');
}

async function browser() {
  return puppeteer.launch({
    executablePath: chromium(),
    headless: true,
    args: ['--no-sandbox', '--disable-dev-shm-usage', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
           '--autoplay-policy=no-user-gesture-required', '--window-size=1280,860'],
    defaultViewport: { width: 1280, height: 860 },
  });
}

// A raw request (no token, a foreign Host, a path with ..): the status line's code.
function raw(url, reqPath, headers = {}) {
  const u = new URL(url);
  return new Promise((resolve) => {
    const req = http.request({ host: u.hostname, port: u.port, path: reqPath, method: 'GET', headers, setHost: !headers.Host },
      (res) => { res.resume(); resolve(res.statusCode); });
    req.on('error', (e) => resolve(`error ${e.code}`));
    req.end();
  });
}

async function refusals(url) {
  const u = new URL(url);
  const token = u.searchParams.get('token');
  const host = `${u.hostname}:${u.port}`;
  const checks = [
    ['no token', await raw(url, '/'), 403],
    ['a wrong token', await raw(url, `/?token=${'0'.repeat(token.length)}`), 403],
    ['the token, another Host (DNS rebinding)', await raw(url, `/?token=${token}`, { Host: `evil.example:${u.port}` }), 403],
    ['the token, another Origin', await raw(url, `/?token=${token}`, { Origin: 'http://evil.example' }), 403],
    ['the token, a path with ..', await raw(url, `/lib/../../../etc/passwd?token=${token}`), 400],
    ['the token, a path outside the site', await raw(url, `/etc/passwd?token=${token}`), 404],
    ['a WebSocket upgrade without the token', await raw(url, '/ws', { Connection: 'Upgrade', Upgrade: 'websocket', 'Sec-WebSocket-Version': '13',
      'Sec-WebSocket-Key': 'dGhlIHNhbXBsZSBub25jZQ==', Origin: `http://${host}` }), 403],
    ['the token', await raw(url, `/?token=${token}`), 200],
  ];
  for (const [what, got, want] of checks) {
    console.log(`request with ${what}: ${got}`);
    if (got !== want) fail(`request with ${what}: ${got}, expected ${want}`);
  }
}

function readCsv(file) {
  const lines = fs.readFileSync(file, 'utf8').trim().split('\n');
  const head = lines[0].split(',');
  const rows = lines.slice(1).map((l) => l.split(','));
  const col = (name) => head.indexOf(name);
  return { head, rows, col };
}

// Luminance grids: the spread (not blank), and the changed cells' centroid against the drawn head's box.
function gridStats(g, nx, ny) {
  const mean = g.reduce((a, b) => a + b, 0) / g.length;
  const sd = Math.sqrt(g.reduce((a, b) => a + (b - mean) ** 2, 0) / g.length);
  return { mean, sd };
}

async function view(url, csvFile, shots) {
  await refusals(url);
  const csv = readCsv(csvFile);
  const t0 = Number(csv.rows[0][csv.col('timestamp')]);
  const b = await browser();
  const page = await b.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  const open = async (t) => {
    await page.goto(`${url}&t=${t}`, { waitUntil: 'load' });
    await page.evaluate(() => window.moodflowView.ready);
  };
  await open(0);
  const names = Object.keys(await page.evaluate(() => window.moodflowView.influences()));
  const channels = names.filter((n) => csv.col(n) >= 0);
  console.log(`the page's model: ${names.length} morph targets, ${channels.length} of them CSV channels; renderer: ${await page.evaluate(() => {
    const gl = document.createElement('canvas').getContext('webgl2'); const d = gl && gl.getExtension('WEBGL_debug_renderer_info');
    return d ? gl.getParameter(d.UNMASKED_RENDERER_WEBGL) : 'unknown'; })}`);
  if (channels.length < 40) fail(`only ${channels.length} of the model's targets are CSV channels`);
  // Two frames: the jaw shut and the jaw open, with the head turned alike (so what changes is the mouth).
  const jaw = csv.col('jawOpen'), ok = csv.col('success');
  const pose = ['pose_pitch_deg', 'pose_yaw_deg', 'pose_roll_deg'].map((c) => csv.col(c));
  const tracked = csv.rows.map((r, i) => i).filter((i) => csv.rows[i][ok] === '1');
  const byJaw = [...tracked].sort((a, b) => Number(csv.rows[a][jaw]) - Number(csv.rows[b][jaw]));
  const q = Math.max(1, Math.floor(byJaw.length / 5));
  let best = null;
  for (const a of byJaw.slice(0, q)) {
    for (const o of byJaw.slice(-q)) {
      const d = pose.reduce((s, c) => s + Math.abs(Number(csv.rows[a][c]) - Number(csv.rows[o][c])), 0);
      if (!best || d < best.d) best = { a, o, d };
    }
  }
  const frames = [['shut', best.a], ['open', best.o]];
  const grids = {};
  const nx = 50, ny = 31;
  for (const [label, k] of frames) {
    const t = Number(csv.rows[k][csv.col('timestamp')]) - t0;
    await open(t);
    const inf = await page.evaluate(() => window.moodflowView.influences());
    let worst = 0, worstName = '';
    for (const n of channels) {
      const d = Math.abs(inf[n] - Number(csv.rows[k][csv.col(n)]));
      if (d > worst) { worst = d; worstName = n; }
    }
    console.log(`t = ${t.toFixed(4)} s (frame ${csv.rows[k][0]}, jaw ${label}: jawOpen ${csv.rows[k][jaw]}): the page's morph weights vs the CSV's: largest difference ${worst.toExponential(2)} (${worstName})`);
    if (!(worst <= 1e-4)) fail(`t = ${t}: morph weight ${worstName} differs from the CSV by ${worst}`);
    // The head node's rotation: the CSV's head pose (head_* columns, what gltf_export's pose input got).
    const h = await page.evaluate(() => window.moodflowView.headAngles());
    if (csv.col('head_pitch_deg') >= 0 && csv.rows[k][csv.col('head_pitch_deg')] !== '') {
      const dh = Math.max(...['pitch', 'yaw', 'roll'].map((a) => Math.abs(h[a] - Number(csv.rows[k][csv.col(`head_${a}_deg`)]))));
      console.log(`  head: pitch ${h.pitch.toFixed(3)}°, yaw ${h.yaw.toFixed(3)}°, roll ${h.roll.toFixed(3)}°; largest difference from the CSV's ${dh.toFixed(4)}°`);
      if (!(dh <= 0.01)) fail(`t = ${t}: the head is ${dh}° from the CSV's pose`);
    }
    grids[label] = await page.evaluate((a, b) => window.moodflowView.grid(a, b), nx, ny);
    await page.screenshot({ path: path.join(shots, `view_${label}.png`) });
    // The timeline scrubbed to the same time from elsewhere, the end included (where the clip stops), gives the same
    // weights.
    await page.evaluate(() => window.moodflowView.seek(window.moodflowView.duration));
    await page.evaluate((s) => window.moodflowView.seek(s), t > 0.5 ? 0 : 1);
    await page.evaluate((s) => window.moodflowView.seek(s), t);
    const again = await page.evaluate(() => window.moodflowView.influences());
    const scrub = Math.max(...channels.map((n) => Math.abs(again[n] - inf[n])));
    if (!(scrub <= 1e-6)) fail(`t = ${t}: scrubbing back gives weights ${scrub} away`);
  }
  for (const [label] of frames) {
    const s = gridStats(grids[label], nx, ny);
    console.log(`screenshot, jaw ${label}: luminance mean ${s.mean.toFixed(1)}, spread ${s.sd.toFixed(1)}`);
    if (!(s.sd > 8)) fail(`the ${label} screenshot is blank (spread ${s.sd.toFixed(1)})`);
  }
  // Where the two pictures differ: the drawn head's box (cells off the background), the changed cells' centroid.
  const bg = grids.shut[0];
  let top = ny, bottom = -1, changed = 0, cy = 0, maxd = 0;
  for (let y = 0; y < ny; ++y) {
    for (let x = 0; x < nx; ++x) {
      const i = y * nx + x;
      if (Math.abs(grids.shut[i] - bg) > 6) { top = Math.min(top, y); bottom = Math.max(bottom, y); }
      const d = Math.abs(grids.open[i] - grids.shut[i]);
      maxd = Math.max(maxd, d);
      if (d > 3) { changed++; cy += y; }
    }
  }
  cy = changed ? cy / changed : -1;
  const mid = (top + bottom) / 2;
  console.log(`jaw shut vs open: ${changed} of ${nx * ny} cells changed (largest ${maxd.toFixed(1)}), their centre at row ${cy.toFixed(1)}; the head spans rows ${top}-${bottom}`);
  if (changed === 0) fail('the two screenshots do not differ');
  else if (!(cy > mid)) fail(`the pictures differ around row ${cy.toFixed(1)}, not in the lower half of the head (${top}-${bottom})`);
  // Playing moves the clock (the sound's, when there is one).
  const before = await page.evaluate(() => window.moodflowView.time());
  await page.evaluate(() => window.moodflowView.seek(0));
  await page.evaluate(() => window.moodflowView.play());
  await sleep(800);
  const after = await page.evaluate(() => window.moodflowView.time());
  await page.evaluate(() => window.moodflowView.pause());
  console.log(`play for 0.8 s: the page's clock went from 0 to ${after.toFixed(2)} s (it was at ${before.toFixed(2)})`);
  if (!(after > 0.3)) fail(`playing for 0.8 s moved the clock to ${after} s`);
  if (errors.length) fail(`the page reported errors: ${errors.join(' | ')}`);
  await b.close();
}

async function waitFor(page, fn, arg, seconds) {
  const until = Date.now() + seconds * 1000;
  while (Date.now() < until) {
    if (await page.evaluate(fn, arg).catch(() => false)) return true;
    await sleep(200);
  }
  return false;
}

async function monitor(url, shots) {
  const b = await browser();
  const page = await b.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  for (let i = 0; ; ++i) {
    try {
      await page.goto(url, { waitUntil: 'load' });
      break;
    } catch (e) {
      if (i > 100) throw e;
      await sleep(200);
    }
  }
  await refusals(url);
  // The first run: frames arrive, α and the latency change from frame to frame, statistics arrive.
  if (!(await waitFor(page, () => window.moodflowMonitor.frames >= 1, null, 30))) fail('no frame reached the page');
  const seen = { alpha: new Set(), latency: new Set(), frames: new Set() };
  const until = Date.now() + 3000;
  while (Date.now() < until) {
    const s = await page.evaluate(() => window.moodflowMonitor.state);
    if (s?.expression) seen.alpha.add(JSON.stringify(s.expression.alpha));
    if (s?.latency_ms != null) seen.latency.add(s.latency_ms);
    if (s) seen.frames.add(s.frame);
    await sleep(100);
  }
  const m1 = await page.evaluate(() => ({ run: window.moodflowMonitor.run, frames: window.moodflowMonitor.frames, stats: window.moodflowMonitor.stats,
                                          state: window.moodflowMonitor.state, influences: window.moodflowMonitor.influences() }));
  console.log(`first run ${m1.run}: ${m1.frames} frames received; over 3 s: ${seen.frames.size} frame numbers, ${seen.alpha.size} different α, ${seen.latency.size} different latencies`);
  if (seen.alpha.size < 2) fail(`α did not update (${seen.alpha.size} values)`);
  if (seen.latency.size < 2) fail(`the latency did not update (${seen.latency.size} values)`);
  if (!m1.stats || !m1.stats.nodes.length) fail('no statistics reached the page');
  else {
    const track = m1.stats.nodes.find((n) => n.type === 'face_tracker');
    const sink = m1.stats.nodes.find((n) => n.type === 'web_monitor');
    console.log(`statistics: ${m1.stats.nodes.length} nodes; face_tracker ${track?.calls} calls, compute p50/p99 ${track?.compute_us.map((v) => v.toFixed(0)).join('/')} µs; web_monitor latency p50/p99 ${sink?.latency_ms?.map((v) => v.toFixed(1)).join('/')} ms; dropped frames ${m1.stats.dropped}`);
    if (!track || !(track.calls > 0)) fail('the statistics show no face_tracker calls');
    if (!sink || !sink.latency_ms) fail("the statistics show no web_monitor latency");
  }
  // The avatar follows the frames: the page's jawOpen is the last frame's.
  if (m1.state?.channels) {
    const i = m1.state.channels.names.indexOf('jawOpen');
    const want = m1.state.channels.values[i], got = m1.influences.jawOpen;
    console.log(`the avatar's jawOpen ${got} for the last frame's ${want}`);
    if (!(Math.abs(got - want) < 1e-6)) fail(`the avatar's jawOpen ${got} is not the last frame's ${want}`);
  }
  const grid = await page.evaluate(() => window.moodflowMonitor.grid(50, 31));
  const s = gridStats(grid);
  if (!(s.sd > 8)) fail(`the monitor's avatar is blank (spread ${s.sd.toFixed(1)})`);
  await page.screenshot({ path: path.join(shots, 'monitor.png') });
  // The graph stops and starts again (web_test.sh): the page reconnects by itself and follows the new run.
  console.log('RESTART');
  if (!(await waitFor(page, (r) => window.moodflowMonitor.run !== r && window.moodflowMonitor.connected, m1.run, 60))) {
    fail('the page did not reconnect to the next run');
  } else {
    const f0 = await page.evaluate(() => window.moodflowMonitor.frames);
    const more = await waitFor(page, (f) => window.moodflowMonitor.frames > f + 5, f0, 20);
    const m2 = await page.evaluate(() => ({ run: window.moodflowMonitor.run, runs: window.moodflowMonitor.runs, connections: window.moodflowMonitor.connections }));
    console.log(`after the restart: run ${m2.run} (runs seen ${m2.runs.join(', ')}), ${m2.connections} connections; frames again: ${more}`);
    if (!more) fail('no frames after the reconnect');
  }
  if (errors.length) fail(`the page reported errors: ${errors.join(' | ')}`);
  await b.close();
}

const [mode, ...args] = process.argv.slice(2);
try {
  if (mode === 'view') await view(args[0], args[1], args[2]);
  else if (mode === 'monitor') await monitor(args[0], args[1]);
  else throw new Error('usage: browser_check.mjs view URL CSV SHOTS | monitor URL SHOTS');
} catch (e) {
  fail(String(e.stack || e));
}
process.exit(failures.length ? 1 : 0);
