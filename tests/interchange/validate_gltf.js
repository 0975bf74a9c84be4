// Usage: node validate.js FILE...  Prints one JSON line per file; exits 1 when any has errors or warnings.
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');
(async () => {
  let bad = 0;
  for (const file of process.argv.slice(2)) {
    const data = new Uint8Array(fs.readFileSync(file));
    const report = await validator.validateBytes(data, {
      uri: path.basename(file),
      externalResourceFunction: (uri) => Promise.reject(new Error('external resource ' + uri)),
    });
    const i = report.issues;
    console.log(JSON.stringify({file, errors: i.numErrors, warnings: i.numWarnings, infos: i.numInfos, hints: i.numHints,
                                messages: i.messages.filter(m => m.severity <= 1).slice(0, 10)}));
    if (i.numErrors || i.numWarnings) bad = 1;
  }
  process.exit(bad);
})().catch(e => { console.error(e); process.exit(2); });
