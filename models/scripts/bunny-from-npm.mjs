// Converts the Stanford bunny of the npm package `bunny` (1.0.1) to OBJ.
//
//   mkdir -p /tmp/bunny && cd /tmp/bunny && npm pack bunny@1.0.1 && tar xzf bunny-1.0.1.tgz
//   node models/scripts/bunny-from-npm.mjs /tmp/bunny/package > models/bunny.obj
//
// The package stores `positions` ([x, y, z]) and `cells` (0-based vertex triples).
// Coordinates are written unchanged; faces become 1-based. Normals are left to the
// loader (area-weighted), as the package has none.
import { createRequire } from "node:module";
import path from "node:path";

const dir = process.argv[2];
if (!dir) {
  console.error("usage: bunny-from-npm.mjs PATH/TO/bunny/package");
  process.exit(2);
}
const require = createRequire(import.meta.url);
const bunny = require(path.resolve(dir));
const out = [
  "# Stanford bunny, from the npm package bunny@1.0.1 (mikolalysenko/bunny)",
  "# Source: Stanford 3D Scanning Repository, http://graphics.stanford.edu/data/3Dscanrep/",
  "# Licence: the npm package is marked Public Domain; the Stanford repository asks for credit.",
  "# Made by: models/scripts/bunny-from-npm.mjs",
  "o bunny",
];
for (const [x, y, z] of bunny.positions) out.push(`v ${x} ${y} ${z}`);
for (const [a, b, c] of bunny.cells) out.push(`f ${a + 1} ${b + 1} ${c + 1}`);
process.stdout.write(out.join("\n") + "\n");
