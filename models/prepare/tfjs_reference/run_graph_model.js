// Run a TF.js graph model (model.json + weight shards) with the TF.js CPU backend: the
// reference runtime that models/prepare/verify.py compares the converted ONNX model with.
//
//   node run_graph_model.js MODEL_JSON REQUEST_JSON OUT_DIR
//
// REQUEST_JSON: {"outputs": ["node", "node:1", ...],   (graph node names; intermediates allowed)
//                "runs": [{"name": {"file": "x.bin", "dtype": "int32", "shape": [..]}}, ...]}
// The model is loaded once and executed once per run. Writes OUT_DIR/<run>_<i>.bin
// (little-endian raw data) and OUT_DIR/index.json ([[{"name", "dtype", "shape", "file"}]] per
// run). Any error exits non-zero with a message.
'use strict';

const fs = require('fs');
const path = require('path');
const tf = require('@tensorflow/tfjs-core');
require('@tensorflow/tfjs-backend-cpu');
const tfconv = require('@tensorflow/tfjs-converter');

function fail(msg) {
  process.stderr.write(`run_graph_model: ${msg}\n`);
  process.exit(1);
}

async function main() {
  // The node-backend advertisement and the "use execute()" hint are not errors.
  const warn = console.warn;
  console.warn = (...a) => (String(a[0]).includes('execute()') ? undefined : warn(...a));
  const [modelJson, requestJson, outDir] = process.argv.slice(2);
  if (!outDir) fail('usage: node run_graph_model.js MODEL_JSON REQUEST_JSON OUT_DIR');
  await tf.setBackend('cpu');
  await tf.ready();
  const model = JSON.parse(fs.readFileSync(modelJson, 'utf8'));
  const dir = path.dirname(modelJson);
  const specs = [];
  const shards = [];
  for (const group of model.weightsManifest) {
    for (const p of group.paths) shards.push(fs.readFileSync(path.join(dir, p)));
    specs.push(...group.weights);
  }
  const all = Buffer.concat(shards);
  const weightData = all.buffer.slice(all.byteOffset, all.byteOffset + all.byteLength);
  const handler = tf.io.fromMemory({
    modelTopology: model.modelTopology,
    weightSpecs: specs,
    weightData,
    format: model.format,
    generatedBy: model.generatedBy,
    convertedBy: model.convertedBy,
    signature: model.signature,
  });
  const graph = await tfconv.loadGraphModel(handler);
  const request = JSON.parse(fs.readFileSync(requestJson, 'utf8'));
  fs.mkdirSync(outDir, { recursive: true });
  const index = [];
  for (let r = 0; r < request.runs.length; r++) {
    const feeds = {};
    for (const [name, spec] of Object.entries(request.runs[r])) {
      const buf = fs.readFileSync(path.join(path.dirname(requestJson), spec.file));
      const ab = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
      const data = spec.dtype === 'int32' ? new Int32Array(ab) : new Float32Array(ab);
      const n = spec.shape.reduce((a, b) => a * b, 1);
      if (data.length !== n) fail(`run ${r} input ${name}: ${data.length} values for shape ${spec.shape}`);
      feeds[name] = tf.tensor(data, spec.shape, spec.dtype);
    }
    const outs = await graph.executeAsync(feeds, request.outputs);
    const list = Array.isArray(outs) ? outs : [outs];
    const entries = [];
    for (let i = 0; i < list.length; i++) {
      const t = list[i];
      const data = await t.data();
      const file = `${r}_${i}.bin`;
      fs.writeFileSync(path.join(outDir, file), Buffer.from(data.buffer, data.byteOffset, data.byteLength));
      entries.push({ name: request.outputs[i], dtype: t.dtype, shape: t.shape, file });
      t.dispose();
    }
    Object.values(feeds).forEach((t) => t.dispose());
    index.push(entries);
  }
  fs.writeFileSync(path.join(outDir, 'index.json'), JSON.stringify(index));
}

main().catch((e) => fail(e && e.stack ? e.stack : String(e)));
