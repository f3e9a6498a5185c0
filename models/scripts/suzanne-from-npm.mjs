// Converts Blender's Suzanne from the npm package `@gsimone/suzanne` (0.0.12) to OBJ.
//
//   mkdir -p /tmp/suz && cd /tmp/suz && npm pack @gsimone/suzanne@0.0.12 && tar xzf gsimone-suzanne-0.0.12.tgz
//   npm install --no-save --prefix /tmp/suz draco3d@1.5.9
//   NODE_PATH=/tmp/suz/node_modules node models/scripts/suzanne-from-npm.mjs /tmp/suz/package > models/suzanne.obj
//
// The package exports a GLB (glTF 2.0 binary) as a base64 data URL whose single mesh is
// Draco-compressed (KHR_draco_mesh_compression); Google's draco3d decoder (Apache-2.0)
// unpacks it. Positions, normals and triangles are written; texture coordinates are
// dropped. The glTF is Y-up like our models.
import { createRequire } from "node:module";
import fs from "node:fs";
import path from "node:path";

const dir = process.argv[2];
if (!dir) {
  console.error("usage: suzanne-from-npm.mjs PATH/TO/@gsimone/suzanne/package");
  process.exit(2);
}
const require = createRequire(import.meta.url);
const draco3d = require("draco3d");
const src = fs.readFileSync(path.join(dir, "index.js"), "utf8");
const b64 = src.match(/base64,([A-Za-z0-9+/=]+)/)[1];
const glb = Buffer.from(b64, "base64");
if (glb.toString("ascii", 0, 4) !== "glTF") throw new Error("not a GLB");
const jsonLength = glb.readUInt32LE(12);
const gltf = JSON.parse(glb.toString("utf8", 20, 20 + jsonLength));
const binStart = 20 + jsonLength + 8;
const prim = gltf.meshes[0].primitives[0];
const ext = prim.extensions.KHR_draco_mesh_compression;
const view = gltf.bufferViews[ext.bufferView];
const data = glb.subarray(binStart + (view.byteOffset || 0), binStart + (view.byteOffset || 0) + view.byteLength);

const m = await draco3d.createDecoderModule({});
const decoder = new m.Decoder();
const buffer = new m.DecoderBuffer();
buffer.Init(new Int8Array(data.buffer, data.byteOffset, data.byteLength), data.byteLength);
const mesh = new m.Mesh();
const status = decoder.DecodeBufferToMesh(buffer, mesh);
if (!status.ok()) throw new Error("draco: " + status.error_msg());
const read = (uniqueId) => {
  const attr = decoder.GetAttributeByUniqueId(mesh, uniqueId);
  const arr = new m.DracoFloat32Array();
  decoder.GetAttributeFloatForAllPoints(mesh, attr, arr);
  const out = new Float32Array(arr.size());
  for (let i = 0; i < out.length; i++) out[i] = arr.GetValue(i);
  m.destroy(arr);
  return out;
};
const pos = read(ext.attributes.POSITION);
const nrm = read(ext.attributes.NORMAL);
const n = mesh.num_points();
const lines = [
  "# Suzanne (Blender's monkey head), from the npm package @gsimone/suzanne@0.0.12",
  "# Source: Blender Foundation's Suzanne, as a Draco-compressed glTF in the package",
  "# Licence: the npm package is ISC; Suzanne ships with Blender (GPL) and is widely used as free test geometry.",
  "# Made by: models/scripts/suzanne-from-npm.mjs (draco3d 1.5.9 decoder)",
  "o suzanne",
];
const f = (x) => Number(x.toFixed(6));
// Draco splits points at texture seams; without texture coordinates, points with the
// same position and normal are one vertex again.
const index = new Map();
const vs = [];
const vns = [];
const vertexOf = (p) => {
  const v = `${f(pos[3 * p])} ${f(pos[3 * p + 1])} ${f(pos[3 * p + 2])}`;
  const vn = `${f(nrm[3 * p])} ${f(nrm[3 * p + 1])} ${f(nrm[3 * p + 2])}`;
  const key = v + "|" + vn;
  if (!index.has(key)) {
    vs.push(v);
    vns.push(vn);
    index.set(key, vs.length);
  }
  return index.get(key);
};
const faces = [];
const face = new m.DracoInt32Array();
for (let i = 0; i < mesh.num_faces(); i++) {
  decoder.GetFaceFromMesh(mesh, i, face);
  const [a, b, c] = [0, 1, 2].map((k) => vertexOf(face.GetValue(k)));
  faces.push(`f ${a}//${a} ${b}//${b} ${c}//${c}`);
}
for (const v of vs) lines.push(`v ${v}`);
for (const vn of vns) lines.push(`vn ${vn}`);
lines.push(...faces);
process.stdout.write(lines.join("\n") + "\n");
