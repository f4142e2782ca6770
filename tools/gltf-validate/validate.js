// Runs the Khronos glTF validator (npm gltf-validator, pinned in package-lock.json; installed by
// scripts/install-deps.sh) on .glb / .gltf files and prints, per file, the counts and every
// message. Exit status: 0 when no file has an error or a warning (infos and hints are allowed),
// 1 otherwise, 2 on bad usage or a missing validator.
//   node tools/gltf-validate/validate.js FILE...
'use strict';
const fs = require('fs');
const path = require('path');

let validator;
try {
  validator = require('gltf-validator');
} catch (e) {
  console.error('validate.js: the gltf-validator package is missing: run scripts/install-deps.sh');
  process.exit(2);
}
const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node validate.js FILE.{glb,gltf}...');
  process.exit(2);
}
const severities = ['error', 'warning', 'info', 'hint'];

(async () => {
  let bad = 0;
  for (const file of files) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
      uri: path.basename(file),
      maxIssues: 0, // all of them
      externalResourceFunction: (uri) =>
        fs.promises.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))),
    });
    const i = report.issues;
    console.log(`${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos, ` +
      `${i.numHints} hints (${report.validatorVersion})`);
    for (const m of i.messages)
      console.log(`  ${severities[m.severity]} ${m.code} ${m.pointer || ''}: ${m.message}`);
    if (i.numErrors > 0 || i.numWarnings > 0) bad = 1;
  }
  process.exit(bad);
})().catch((e) => {
  console.error('validate.js: ' + (e && e.message ? e.message : e));
  process.exit(2);
});
