// Parse a BPMN file with bpmn-moddle (the bpmn-js parser) and lint it with bpmnlint.
// usage: node check_bpmn.mjs <node_modules dir> <diagram.bpmn> <.bpmnlintrc>
// Prints one JSON object: {elements, warnings: [msg], reports: [{rule, id, category, message}]}.
import { readFile } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';

const [modules, diagram, rcFile] = process.argv.slice(2);
const require = createRequire(join(resolve(modules), 'package.json'));
const { BpmnModdle } = await import(pathToFileURL(require.resolve('bpmn-moddle')).href);
const Linter = require('bpmnlint/lib/linter');
const NodeResolver = require('bpmnlint/lib/resolver/node-resolver');

const xml = await readFile(diagram, 'utf8');
const moddle = new BpmnModdle();
const { rootElement, warnings, elementsById } = await moddle.fromXML(xml);

const config = JSON.parse(await readFile(rcFile, 'utf8'));
const linter = new Linter({ config, resolver: new NodeResolver({ require }) });
const results = await linter.lint(rootElement);

const reports = [];
for (const [rule, list] of Object.entries(results)) {
  for (const r of list) {
    reports.push({ rule, id: r.id || '', category: r.category, message: r.message });
  }
}
console.log(JSON.stringify({
  elements: Object.keys(elementsById || {}).length,
  warnings: warnings.map((w) => w.message),
  reports,
}));
