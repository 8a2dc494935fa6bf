// Validates Foxglove messages against the official JSON schemas of @foxglove/schemas,
// and asesim's own channels (schema name asesim.*) against the schema their channel
// carries (schema_text, JSON Schema draft 2020-12, as the recorder wrote it): a schema
// that describes its bytes.
// Input: a JSON-lines file, one {"topic", "schema_name", "schema_encoding",
// "message_encoding", "schema_text", "data"} per message (data: the message's JSON text).
// Prints "N passed, N failed" and exits non-zero on any failure.
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";

// Both packages are CommonJS.
const require = createRequire(import.meta.url);
const Ajv = require("ajv").default;
const Ajv2020 = require("ajv/dist/2020").default;
const schemas = require("@foxglove/schemas/jsonschema");

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs MESSAGES.jsonl");
  process.exit(2);
}
const ajv = new Ajv({ allErrors: true, strict: false });
const compiled = new Map();
// schemars writes "format": "double", "uint64", ...: annotations, not checked here.
const ajv2020 = new Ajv2020({ allErrors: true, strict: false, validateFormats: false });
let passed = 0;
let failed = 0;
for (const line of readFileSync(file, "utf8").split("\n")) {
  if (!line.trim()) continue;
  const m = JSON.parse(line);
  const problems = [];
  if (m.schema_name.startsWith("asesim.")) {
    if (m.schema_encoding !== "jsonschema") problems.push(`schema encoding ${m.schema_encoding}, not jsonschema`);
    if (m.message_encoding !== "json") problems.push(`message encoding ${m.message_encoding}, not json`);
    const key = `asesim:${m.schema_text}`;
    if (!compiled.has(key)) compiled.set(key, ajv2020.compile(JSON.parse(m.schema_text)));
    const validate = compiled.get(key);
    if (!validate(JSON.parse(m.data))) problems.push(ajv2020.errorsText(validate.errors));
    if (problems.length) {
      failed++;
      if (failed <= 10) console.error(`${m.topic} #${m.index}: ${problems.join("; ")}`);
    } else {
      passed++;
    }
    continue;
  }
  const short = m.schema_name.replace(/^foxglove\./, "");
  const schema = schemas[short];
  if (!m.schema_name.startsWith("foxglove.") || !schema) problems.push(`no Foxglove schema ${m.schema_name}`);
  if (m.schema_encoding !== "jsonschema") problems.push(`schema encoding ${m.schema_encoding}, not jsonschema`);
  if (m.message_encoding !== "json") problems.push(`message encoding ${m.message_encoding}, not json`);
  if (schema) {
    if (m.schema_text !== undefined && JSON.stringify(JSON.parse(m.schema_text)) !== JSON.stringify(schema)) {
      problems.push("the schema in the recording is not the official one");
    }
    if (!compiled.has(short)) compiled.set(short, ajv.compile(schema));
    const validate = compiled.get(short);
    if (!validate(JSON.parse(m.data))) problems.push(ajv.errorsText(validate.errors));
  }
  if (problems.length) {
    failed++;
    if (failed <= 10) console.error(`${m.topic} #${m.index}: ${problems.join("; ")}`);
  } else {
    passed++;
  }
}
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed > 0 || passed === 0 ? 1 : 0);
