// moodflow view: the file's first animation on its model (three.js AnimationMixer), the speech in sync through Web
// Audio (the animation's clock is the sound's while it plays), play/pause, a timeline to scrub, the strongest
// channels and the head pose. `?t=SECONDS` opens it paused at that time. For tests and scripts, window.moodflowView
// has: ready (a promise), time(), duration, seek(t), play(), pause(), influences(), headAngles().
import { Avatar, drawBars, drawPairs } from '/avatar.js';
import * as THREE from 'three';

const $ = (id) => document.getElementById(id);
const avatar = new Avatar($('canvas'));
let mixer = null, action = null, duration = 0;
let audioCtx = null, audioBuffer = null, source = null;
let playing = false, startedAt = 0, offset = 0;  // playing: time = now - startedAt; paused: time = offset

function clock() { return audioCtx ? audioCtx.currentTime : performance.now() / 1000; }
function time() { return playing ? Math.min(duration, clock() - startedAt) : offset; }

function apply(t) {
  if (!mixer) return;
  // A LoopOnce action that reached its end pauses itself (three.js), and a paused one would stay at 0 after a seek.
  action.paused = false;
  action.enabled = true;
  mixer.setTime(Math.min(t, duration));
  $('timeline').value = duration ? t / duration : 0;
  $('clock').textContent = `${t.toFixed(2)} / ${duration.toFixed(2)} s`;
  drawBars($('bars'), avatar.strongest(10));
  const h = avatar.headAngles();
  drawPairs($('head'), h ? ['pitch', 'yaw', 'roll'].map((k) => [k, `${h[k].toFixed(1)}°`]) : [['head', 'no head node']]);
}

function play() {
  if (playing || !mixer) return;
  if (offset >= duration) offset = 0;
  if (audioCtx && audioBuffer) {
    audioCtx.resume();
    source = audioCtx.createBufferSource();
    source.buffer = audioBuffer;
    source.connect(audioCtx.destination);
    source.start(0, Math.min(offset, audioBuffer.duration));
  }
  startedAt = clock() - offset;
  playing = true;
  $('play').textContent = 'Pause';
}

function pause() {
  if (!playing) return;
  offset = time();
  playing = false;
  if (source) { source.stop(); source.disconnect(); source = null; }
  $('play').textContent = 'Play';
}

function seek(t) {
  const was = playing;
  pause();
  offset = Math.max(0, Math.min(duration, t));
  apply(offset);
  if (was) play();
}

function frame() {
  if (playing) {
    const t = time();
    apply(t);
    if (t >= duration) pause();
  }
  avatar.render();
  requestAnimationFrame(frame);
}

async function start() {
  const info = await (await fetch('/info.json')).json();
  $('title').textContent = info.audio ? `${info.name} · ${info.audio_name}` : info.name;
  document.title = `moodflow view · ${info.name}`;
  const gltf = await avatar.load(info.model);
  if (!gltf.animations.length) throw new Error(`${info.name} has no animation`);
  mixer = new THREE.AnimationMixer(gltf.userData.vrm ? gltf.userData.vrm.scene : gltf.scene);
  action = mixer.clipAction(gltf.animations[0]);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  duration = gltf.animations[0].duration;
  if (info.audio) {
    audioCtx = new AudioContext();
    audioBuffer = await audioCtx.decodeAudioData(await (await fetch('/audio.wav')).arrayBuffer());
    audioCtx.suspend();
  }
  const q = new URLSearchParams(location.search);
  offset = q.has('t') ? Math.max(0, Math.min(duration, Number(q.get('t')) || 0)) : 0;
  apply(offset);
  $('play').disabled = $('timeline').disabled = false;
  $('play').onclick = () => (playing ? pause() : play());
  $('timeline').oninput = (e) => seek(Number(e.target.value) * duration);
  window.addEventListener('keydown', (e) => { if (e.code === 'Space') { e.preventDefault(); playing ? pause() : play(); } });
  requestAnimationFrame(frame);
}

const ready = start().catch((e) => { $('error').textContent = String(e); throw e; });
window.moodflowView = {
  ready, time, seek, play, pause,
  get duration() { return duration; },
  get playing() { return playing; },
  influences: () => avatar.influences(),
  headAngles: () => avatar.headAngles(),
  render: () => avatar.render(),
  grid: (nx, ny) => avatar.grid(nx, ny),
};
