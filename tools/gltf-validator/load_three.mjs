// Loads glTF files with three.js's GLTFLoader (what a web viewer uses) and plays their first animation: prints the
// meshes, morph targets, the clip's duration and tracks, and a morph influence after 0.5 s of playback. Exits 1 when
// a file does not load or has no animation. Usage: node load_three.mjs FILE...
import { readFile } from 'node:fs/promises';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

let failed = false;
for (const file of process.argv.slice(2)) {
  const bytes = await readFile(file);
  const ab = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  try {
    const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(ab, '', resolve, reject));
    let meshes = 0, targets = 0, driven = null;
    gltf.scene.traverse((o) => {
      if (o.isMesh) {
        meshes++;
        targets += o.morphTargetInfluences ? o.morphTargetInfluences.length : 0;
        if (o.morphTargetInfluences && !driven) driven = o;
      }
    });
    const clip = gltf.animations[0];
    if (!clip) throw new Error('no animation');
    const mixer = new THREE.AnimationMixer(gltf.scene);
    mixer.clipAction(clip).play();
    mixer.update(0.5);
    const peak = driven ? Math.max(...driven.morphTargetInfluences) : 0;
    console.log(`${file}: three.js r${THREE.REVISION}: ${meshes} meshes, ${targets} morph targets, clip ${clip.duration.toFixed(2)} s ` +
                `with ${clip.tracks.length} tracks (${clip.tracks.map((t) => t.name.split('.').pop()).join(', ')}); largest influence at 0.5 s ${peak.toFixed(3)}`);
  } catch (e) {
    console.log(`${file}: three.js cannot load it: ${e.message ?? e}`);
    failed = true;
  }
}
process.exit(failed ? 1 : 0);
