// Validate glTF / GLB files with the Khronos glTF-Validator and print one JSON report per file.
//
// Usage: node tools/gltf_validate.mjs FILE [FILE ...]
//
// Prints a JSON array on stdout, one entry per file: the validator's report (without a
// timestamp) plus "validatorVersion". Exits 0 when every file has zero errors, 1 when some
// file has errors, 2 when a file cannot be read or the validator rejects it outright.
// Install the pinned validator first: npm ci --prefix tools

import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

async function validateFile(file) {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 0,
    writeTimestamp: false,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
  });
  report.validatorVersion = validator.version();
  return report;
}

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node tools/gltf_validate.mjs FILE [FILE ...]");
  process.exit(2);
}
try {
  const reports = [];
  for (const file of files) reports.push(await validateFile(file));
  console.log(JSON.stringify(reports, null, 2));
  process.exit(reports.some((r) => r.issues.numErrors > 0) ? 1 : 0);
} catch (error) {
  console.error(`gltf_validate: ${error}`);
  process.exit(2);
}
