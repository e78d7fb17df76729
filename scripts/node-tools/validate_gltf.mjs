// The Khronos glTF validator (npm `gltf-validator`) on one .glb/.gltf file: prints its report's
// issue summary and every message as JSON; exit 0 when there are no errors, 1 otherwise.
// Usage: node scripts/node-tools/validate_gltf.mjs FILE
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

const file = process.argv[2];
if (!file) {
  console.error("usage: validate_gltf.mjs FILE");
  process.exit(2);
}
const data = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(data, { uri: file, maxIssues: 100 });
console.log(JSON.stringify({
  validatorVersion: report.validatorVersion,
  issues: {
    numErrors: report.issues.numErrors,
    numWarnings: report.issues.numWarnings,
    numInfos: report.issues.numInfos,
    numHints: report.issues.numHints,
    messages: report.issues.messages,
  },
  info: report.info,
}));
process.exit(report.issues.numErrors === 0 ? 0 : 1);
