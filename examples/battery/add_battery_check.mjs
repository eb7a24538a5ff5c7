// Add a battery check after the Transition Action of the cavex robot diagram, as a modeler would:
// read the diagram with bpmn-moddle (the model layer of bpmn-js), add the elements, write it back.
//
// usage: node add_battery_check.mjs <node_modules dir> <robot.bpmn> <out.bpmn>
//
// The check is a service task whose spiffworkflow:serviceTaskOperator names the plugin's
// operation `check_battery`; its error boundary (BATTERY_LOW) leads to "Drive Home" and
// "Home?" (a loop, like "Finished Plan?"), then to a terminate end: the robot retires.
import { readFile, writeFile } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';

const [modules, input, output] = process.argv.slice(2);
const require = createRequire(join(resolve(modules), 'package.json'));
const { BpmnModdle } = await import(pathToFileURL(require.resolve('bpmn-moddle')).href);

// The part of SpiffWorkflow's extension schema the robot diagram uses, as a moddle package.
const spiff = {
  name: 'SpiffWorkflow', prefix: 'spiffworkflow', uri: 'http://spiffworkflow.org/bpmn/schema/1.0/core',
  xml: { tagAlias: 'lowerCase' },
  types: [
    { name: 'ServiceTaskOperator', superClass: ['Element'], properties: [
      { name: 'id', isAttr: true, type: 'String' },
      { name: 'resultVariable', isAttr: true, type: 'String' },
      { name: 'parameters', type: 'Parameters' } ] },
    { name: 'Parameters', superClass: ['Element'], properties: [
      { name: 'parameters', isMany: true, type: 'Parameter' } ] },
    { name: 'Parameter', superClass: ['Element'], properties: [
      { name: 'id', isAttr: true, type: 'String' },
      { name: 'type', isAttr: true, type: 'String' },
      { name: 'value', isAttr: true, type: 'String' } ] },
    { name: 'VariableName', superClass: ['Element'], properties: [
      { name: 'value', isBody: true, type: 'String' } ] },
  ],
};

const moddle = new BpmnModdle({ spiffworkflow: spiff });
const { rootElement: defs, warnings } = await moddle.fromXML(await readFile(input, 'utf8'));
if (warnings.length) throw new Error(`reading ${input}: ${warnings.map((w) => w.message).join('; ')}`);

const process_ = defs.rootElements.find((e) => e.$type === 'bpmn:Process' && e.id === 'robot_mission');
const byId = (id) => process_.flowElements.find((e) => e.id === id);
const transition = byId('Task_transition');
const join_ = byId('Gateway_action_join');
const done = byId('Flow_transition_done');
const plane = defs.diagrams[0].plane;

function operator(name, params) {
  const parameters = moddle.create('spiffworkflow:Parameters', {
    parameters: params.map(([id, type, value]) => moddle.create('spiffworkflow:Parameter', { id, type, value })),
  });
  const op = moddle.create('spiffworkflow:ServiceTaskOperator', { id: name, parameters });
  return moddle.create('bpmn:ExtensionElements', { values: [op] });
}

function add(type, attrs) {
  const el = moddle.create(type, attrs);
  process_.flowElements.push(el);
  return el;
}

function flow(id, source, target, waypoints, name) {
  const f = add('bpmn:SequenceFlow', { id, sourceRef: source, targetRef: target, ...(name ? { name } : {}) });
  (source.outgoing = source.outgoing || []).push(f);
  (target.incoming = target.incoming || []).push(f);
  edge(f, waypoints);
  return f;
}

function shape(el, x, y, width, height) {
  const bounds = moddle.create('dc:Bounds', { x, y, width, height });
  plane.planeElement.push(moddle.create('bpmndi:BPMNShape', { id: `${el.id}_di`, bpmnElement: el, bounds }));
}

function edge(f, points) {
  const waypoint = points.map(([x, y]) => moddle.create('dc:Point', { x, y }));
  plane.planeElement.push(moddle.create('bpmndi:BPMNEdge', { id: `${f.id}_di`, bpmnElement: f, waypoint }));
}

function error(id, name, errorCode) {
  const e = moddle.create('bpmn:Error', { id, name, errorCode });
  defs.rootElements.splice(defs.rootElements.indexOf(process_), 0, e);
  return e;
}

function boundary(id, name, task, err, x, y) {
  const b = add('bpmn:BoundaryEvent', {
    id, name, attachedToRef: task, eventDefinitions: [moddle.create('bpmn:ErrorEventDefinition', { errorRef: err })],
  });
  shape(b, x, y, 36, 36);
  return b;
}

const low = error('Error_battery_low', 'Battery low', 'BATTERY_LOW');
const away = error('Error_not_home', 'Not home yet', 'NOT_HOME');

const check = add('bpmn:ServiceTask', {
  id: 'Task_battery_check', name: 'Battery Check',
  extensionElements: operator('check_battery', [['capacity', 'int', '16'], ['reserve', 'int', '1']]),
});
shape(check, 1400, 640, 100, 80);

// Transition Action -> Battery Check -> the join, instead of Transition Action -> the join
done.targetRef = check;
join_.incoming = join_.incoming.filter((f) => f !== done);
check.incoming = [done];
const doneEdge = plane.planeElement.find((e) => e.bpmnElement === done);
doneEdge.waypoint = [[1370, 460], [1385, 460], [1385, 680], [1400, 680]].map(([x, y]) => moddle.create('dc:Point', { x, y }));
flow('Flow_battery_ok', check, join_, [[1450, 640], [1450, 485]]);

const goHome = add('bpmn:ServiceTask', { id: 'Task_go_home', name: 'Drive Home', extensionElements: operator('go_home', []) });
shape(goHome, 1400, 790, 100, 80);
const atHome = add('bpmn:ServiceTask', { id: 'Task_at_home', name: 'Home?', extensionElements: operator('at_home', []) });
shape(atHome, 1560, 790, 100, 80);
const retired = add('bpmn:EndEvent', {
  id: 'End_retired', name: 'Robot retired', eventDefinitions: [moddle.create('bpmn:TerminateEventDefinition')],
});
shape(retired, 1722, 812, 36, 36);

const lowEvent = boundary('Boundary_battery_low', 'battery low', check, low, 1432, 702);
flow('Flow_battery_low', lowEvent, goHome, [[1450, 738], [1450, 790]]);
flow('Flow_driven_one_hop', goHome, atHome, [[1500, 830], [1560, 830]]);
const awayEvent = boundary('Boundary_not_home', 'not home yet', atHome, away, 1592, 852);
flow('Flow_drive_on', awayEvent, goHome, [[1610, 888], [1610, 920], [1450, 920], [1450, 870]]);
flow('Flow_home', atHome, retired, [[1660, 830], [1722, 830]]);

const { xml } = await moddle.toXML(defs, { format: true });
await writeFile(output, xml);
console.log(`wrote ${output}`);
