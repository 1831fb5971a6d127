// Validates glTF/glb files with the Khronos glTF validator (npm gltf-validator).
// Usage: node validate.mjs FILE...   (after `npm ci` in this folder)
// Prints one JSON line per file: {"file", "errors", "warnings", "infos", "messages"} and exits
// with 1 if any file has an error, 2 on bad usage or a file that cannot be read.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node validate.mjs FILE...");
  process.exit(2);
}
let failed = false;
for (const file of files) {
  let data;
  try {
    data = await readFile(file);
  } catch (e) {
    console.error(`${file}: ${e.message}`);
    process.exit(2);
  }
  const report = await validator.validateBytes(new Uint8Array(data), {
    uri: path.basename(file),
    maxIssues: 100,
    externalResourceFunction: (uri) =>
      readFile(path.join(path.dirname(file), decodeURIComponent(uri))).then(
        (b) => new Uint8Array(b),
      ),
  });
  const i = report.issues;
  console.log(
    JSON.stringify({
      file,
      errors: i.numErrors,
      warnings: i.numWarnings,
      infos: i.numInfos,
      messages: i.messages.map((m) => `${m.severity} ${m.code} ${m.pointer ?? ""}: ${m.message}`),
    }),
  );
  if (i.numErrors > 0) failed = true;
}
process.exit(failed ? 1 : 0);
