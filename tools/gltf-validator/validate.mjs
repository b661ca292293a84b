// Validates glTF files with the Khronos validator (npm gltf-validator). Usage: node validate.mjs FILE...
// Prints each file's summary and every error and warning; exits 1 when any file has an error (or a warning with
// --strict).
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

const args = process.argv.slice(2);
const strict = args.includes('--strict');
let failed = false;
for (const file of args.filter((a) => a !== '--strict')) {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 100,
    externalResourceFunction: (uri) => readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
  });
  const { numErrors, numWarnings, numInfos, numHints, messages } = report.issues;
  const info = report.info || {};
  console.log(`${file}: ${numErrors} errors, ${numWarnings} warnings, ${numInfos} infos, ${numHints} hints; ` +
              `${info.animationCount ?? 0} animations, ${info.meshCount ?? 0} meshes, ${info.totalVertexCount ?? 0} vertices`);
  for (const m of messages) if (m.severity <= 1) console.log(`  ${m.severity === 0 ? 'error' : 'warning'} ${m.code} at ${m.pointer}: ${m.message}`);
  if (numErrors > 0 || (strict && numWarnings > 0)) failed = true;
}
process.exit(failed ? 1 : 0);
