// Every module of the page parses and its imports resolve (main.js, which starts the
// session on load, is driven by the browser tests in server/tests/browser.rs).
import test from "node:test";
import assert from "node:assert/strict";
import { readdirSync, readFileSync } from "node:fs";

const dir = new URL("../static/", import.meta.url);
const modules = readdirSync(dir).filter((f) => f.endsWith(".js") && f !== "admin.js");

test("the page's modules load", async () => {
  assert.ok(modules.includes("main.js"));
  for (const m of modules.filter((m) => m !== "main.js")) await import(new URL(m, dir));
});

test("main.js imports only modules that export what it names", async () => {
  const source = readFileSync(new URL("main.js", dir), "utf8");
  const imports = [...source.matchAll(/import\s*\{([^}]*)\}\s*from\s*"\.\/([a-z]+\.js)"/g)];
  assert.ok(imports.length >= 6);
  for (const [, names, file] of imports) {
    const m = await import(new URL(file, dir));
    for (const name of names.split(",").map((n) => n.trim()).filter(Boolean)) assert.ok(name in m, `${file} exports ${name}`);
  }
});
