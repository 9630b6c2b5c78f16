// node validate.mjs FILE.glb…  — prints one JSON line per file with the Khronos
// validator's counts and error messages; exits 1 if any file has an error.
import { readFile } from 'node:fs/promises';
import validator from 'gltf-validator';

let failed = false;
for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, { maxIssues: 50 });
  const errors = report.issues.messages.filter((m) => m.severity === 0);
  if (report.issues.numErrors > 0) failed = true;
  console.log(JSON.stringify({
    file,
    errors: report.issues.numErrors,
    warnings: report.issues.numWarnings,
    messages: errors.map((m) => `${m.code} ${m.pointer ?? ''}: ${m.message}`),
  }));
}
process.exit(failed ? 1 : 0);
