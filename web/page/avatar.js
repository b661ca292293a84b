// The character in a three.js scene, shared by the viewer (view.js) and the live monitor (monitor.js): loads a
// .glb/.gltf/.vrm (three-vrm reads a VRM's extensions; its expression manager is not run, so the file's own morph
// targets take the values, as in the exported animation), finds its morph targets by channel name (the same alias
// rules as moodflow's rig: `eyeBlink_L` = `eyeBlinkLeft`, case and separators ignored) and its head node, frames the
// head, and renders.
import * as THREE from 'three';
import { GLTFLoader } from '/lib/jsm/loaders/GLTFLoader.js';
import { OrbitControls } from '/lib/jsm/controls/OrbitControls.js';
import { VRMLoaderPlugin, VRMUtils } from '/lib/three-vrm.module.js';

// moodflow's channel_key (nodes/common/rig.cpp).
export function channelKey(name) {
  let k = '';
  for (const ch of name) if (!'_ -.'.includes(ch)) k += ch.toLowerCase();
  const n = name.length;
  const sep = n >= 2 && (name[n - 2] === '_' || name[n - 2] === '.');
  if (sep && (k.endsWith('l') || k.endsWith('r'))) k = k.slice(0, -1) + (k.endsWith('l') ? 'left' : 'right');
  return k;
}

const HEAD_NAMES = ['head', 'j_bip_c_head'];

export class Avatar {
  constructor(canvas) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x20242b);
    this.camera = new THREE.PerspectiveCamera(30, 1, 0.01, 100);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 2.0));
    const key = new THREE.DirectionalLight(0xffffff, 2.0);
    key.position.set(0.5, 1, 2);
    this.scene.add(key);
    this.controls = new OrbitControls(this.camera, canvas);
    this.targets = new Map();  // channel key -> [{mesh, index}]
    this.meshes = [];
    this.head = null;
    this.headRest = new THREE.Quaternion();
    this.gltf = null;
    this.root = null;
    this.resize();
    window.addEventListener('resize', () => this.resize());
  }

  resize() {
    const c = this.renderer.domElement;
    const w = c.clientWidth || 640, h = c.clientHeight || 480;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  // Loads the character (replacing the one shown, if any).
  async load(url, headName) {
    if (this.root) {
      this.scene.remove(this.root);
      this.meshes = [];
      this.targets.clear();
      this.head = null;
    }
    const res = await fetch(url, { credentials: 'same-origin' });
    if (!res.ok) throw new Error(`${url}: HTTP ${res.status}`);
    const bytes = await res.arrayBuffer();
    const loader = new GLTFLoader();
    loader.register((parser) => new VRMLoaderPlugin(parser));
    let gltf;
    try {
      gltf = await loader.parseAsync(bytes, '');
    } catch (e) {
      // A VRM extension three-vrm cannot read (a partial humanoid, say): the file is still a glTF; show it as one.
      console.warn(`read without its VRM extension: ${e}`);
      gltf = await new GLTFLoader().parseAsync(bytes, '');
    }
    this.gltf = gltf;
    const root = gltf.userData.vrm ? gltf.userData.vrm.scene : gltf.scene;
    // A VRM 0.x character faces -z; turn it to the camera (as three-vrm's examples do). VRM 1.0 faces +z already.
    if (gltf.userData.vrm) VRMUtils.rotateVRM0(gltf.userData.vrm);
    this.root = root;
    this.scene.add(root);
    root.traverse((o) => {
      if (o.isMesh && o.morphTargetDictionary) {
        this.meshes.push(o);
        for (const [name, index] of Object.entries(o.morphTargetDictionary)) {
          const k = channelKey(name);
          if (!this.targets.has(k)) this.targets.set(k, []);
          this.targets.get(k).push({ mesh: o, index, name });
        }
      }
    });
    const vrmHead = gltf.userData.vrm?.humanoid?.getRawBoneNode?.('head');
    root.traverse((o) => {
      if (this.head) return;
      if ((headName && o.name === headName) || (!headName && HEAD_NAMES.includes(o.name.toLowerCase()))) this.head = o;
    });
    if (!this.head && vrmHead) this.head = vrmHead;
    if (this.head) this.headRest.copy(this.head.quaternion);
    this.frame(root);
    return gltf;
  }

  // The camera on the head (or the whole model), from the front (+z).
  frame(root) {
    root.updateMatrixWorld(true);
    const box = new THREE.Box3();
    if (this.meshes.length) for (const m of this.meshes) box.expandByObject(m);
    else box.setFromObject(root);
    const size = box.getSize(new THREE.Vector3()), centre = box.getCenter(new THREE.Vector3());
    const r = Math.max(size.x, size.y, size.z) * 0.5 || 0.1;
    const d = r / Math.tan((this.camera.fov * Math.PI) / 360) * 1.3;
    this.camera.position.set(centre.x, centre.y, centre.z + d);
    this.camera.near = d / 100;
    this.camera.far = d * 100;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(centre);
    this.controls.update();
  }

  // Channel values by name onto the morph targets they name (others keep theirs).
  setChannels(names, values) {
    for (let i = 0; i < names.length; ++i) {
      const v = values[i];
      if (v === null || v === undefined) continue;
      const t = this.targets.get(channelKey(names[i]));
      if (t) for (const { mesh, index } of t) mesh.morphTargetInfluences[index] = v;
    }
  }

  // The head's rotation as gltf_export writes it: the rest rotation times the pose's (x, y, z, w).
  setHead(q) {
    if (!this.head || !q) return;
    this.head.quaternion.copy(this.headRest).multiply(new THREE.Quaternion(q[0], q[1], q[2], q[3]));
  }

  // {target name: the value a mesh applies now} (the first mesh that has it).
  influences() {
    const out = {};
    for (const m of this.meshes) {
      for (const [name, index] of Object.entries(m.morphTargetDictionary)) {
        if (!(name in out)) out[name] = m.morphTargetInfluences[index];
      }
    }
    return out;
  }

  // The n strongest targets now, [[name, value], ...].
  strongest(n) {
    return Object.entries(this.influences()).sort((a, b) => b[1] - a[1]).slice(0, n);
  }

  // The head's rotation relative to its rest, as pitch/yaw/roll in degrees (moodflow's convention, see
  // gltf_animation.hpp: R = Ry(yaw) Rx(pitch) Rz(roll) in the camera frame; yaw and roll change sign in glTF's).
  headAngles() {
    if (!this.head) return null;
    const rel = this.headRest.clone().invert().multiply(this.head.quaternion);
    const e = new THREE.Euler().setFromQuaternion(rel, 'YXZ');
    const deg = 180 / Math.PI;
    return { pitch: e.x * deg, yaw: -e.y * deg, roll: -e.z * deg };
  }

  render() {
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
  }

  // The rendered picture as an nx × ny grid of mean luminance (0-255), rows from the top: what the tests compare.
  grid(nx, ny) {
    this.render();
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const sum = new Float64Array(nx * ny), n = new Float64Array(nx * ny);
    for (let y = 0; y < h; ++y) {
      const gy = Math.min(ny - 1, Math.floor(((h - 1 - y) * ny) / h));
      for (let x = 0; x < w; ++x) {
        const gx = Math.min(nx - 1, Math.floor((x * nx) / w)), i = (y * w + x) * 4;
        sum[gy * nx + gx] += 0.2126 * px[i] + 0.7152 * px[i + 1] + 0.0722 * px[i + 2];
        n[gy * nx + gx]++;
      }
    }
    return Array.from(sum, (v, i) => v / n[i]);
  }
}

// Bars of the strongest channels into `el`.
export function drawBars(el, pairs) {
  el.replaceChildren(...pairs.map(([name, v]) => {
    const row = document.createElement('div');
    row.className = 'bar';
    const label = document.createElement('span');
    label.textContent = name;
    const fill = document.createElement('i');
    fill.style.width = `${Math.max(0, Math.min(1, v)) * 100}%`;
    const num = document.createElement('b');
    num.textContent = v.toFixed(2);
    row.append(label, fill, num);
    return row;
  }));
}

// Name/value rows into `el` (a two-column grid): pairs [[name, text], ...].
export function drawPairs(el, pairs) {
  el.replaceChildren(...pairs.flatMap(([k, v]) => {
    const a = document.createElement('span'), b = document.createElement('span');
    a.textContent = k;
    b.textContent = v;
    return [a, b];
  }));
}
