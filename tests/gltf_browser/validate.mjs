// Runs the Khronos glTF-Validator on glTF/GLB files and prints one line per file:
//   REPORT {"file": ..., "errors": N, "warnings": N, "infos": N, "hints": N, "messages": [...]}
//
//   node validate.mjs FILE...
// Exit code 0 when every file was validated (whatever it found), 1 when one could not be read.
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

async function validate(file) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 200,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)), (err, data) => (err ? reject(String(err)) : resolve(data)));
      }),
  });
  const issues = report.issues;
  return {
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    // Errors and warnings in full; infos and hints by code only.
    messages: issues.messages.map((m) => (m.severity <= 1 ? `${m.code} ${m.pointer ?? ""}: ${m.message}` : m.code)),
    info: report.info,
  };
}

let failed = false;
for (const file of process.argv.slice(2)) {
  try {
    process.stdout.write("REPORT " + JSON.stringify(await validate(file)) + "\n");
  } catch (e) {
    process.stderr.write(`${file}: ${e}\n`);
    failed = true;
  }
}
process.exit(failed ? 1 : 0);
