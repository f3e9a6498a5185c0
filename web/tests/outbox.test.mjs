// The outbox (web/static/outbox.js) under storages that refuse: nothing is lost while the
// tab is open, a reload finds what a storage took, and a refusal is said once.
import test from "node:test";
import assert from "node:assert/strict";
import { Kept, Outbox } from "../static/outbox.js";

class MemoryStorage {
  constructor() { this.map = new Map(); }
  getItem(k) { return this.map.has(k) ? this.map.get(k) : null; }
  setItem(k, v) { this.map.set(k, String(v)); }
  removeItem(k) { this.map.delete(k); }
}
class RefusingStorage extends MemoryStorage {
  setItem() { const e = new Error("The quota has been exceeded."); e.name = "QuotaExceededError"; throw e; }
}
class BlockedStorage {
  getItem() { throw new Error("SecurityError: access denied"); }
  setItem() { throw new Error("SecurityError: access denied"); }
  removeItem() { throw new Error("SecurityError: access denied"); }
}
const item = (n) => ({ idempotency_key: `k${n}`, trial_key: `shape:x:${n}`, time_ms: 1000 + n });

test("with both storages refusing, answers stay in memory and the refusal is said once", () => {
  let said = 0;
  const box = new Outbox("o", { storages: [new RefusingStorage(), new BlockedStorage()], onUnkept: () => said++ });
  for (let n = 0; n < 42; n++) box.add(item(n));
  assert.equal(box.size, 42);
  assert.equal(said, 1, "said once, not once per answer");
  assert.ok(box.has("shape:x:41"));
  box.remove("k0");
  assert.equal(box.first().idempotency_key, "k1");
  for (let n = 1; n < 42; n++) box.remove(`k${n}`);
  assert.equal(box.size, 0);
});

test("localStorage refused: sessionStorage keeps the answers for a reload", () => {
  const local = new RefusingStorage(), session = new MemoryStorage();
  const box = new Outbox("o", { storages: [local, session] });
  box.add(item(1));
  box.add(item(2));
  const reloaded = new Outbox("o", { storages: [new RefusingStorage(), session] });
  assert.deepEqual(reloaded.all().map((x) => x.idempotency_key), ["k1", "k2"]);
});

test("a storage that takes it again removes the stale copy from the later one", () => {
  const local = new MemoryStorage(), session = new MemoryStorage();
  session.setItem("o", JSON.stringify([item(9)]));
  const box = new Outbox("o", { storages: [local, session] });
  assert.equal(box.size, 1, "read from the storage that had it");
  box.add(item(1));
  assert.equal(session.getItem("o"), null);
  assert.equal(JSON.parse(local.getItem("o")).length, 2);
});

test("unreadable or foreign content is no outbox, and no exception", () => {
  const s = new MemoryStorage();
  s.setItem("o", "{not json");
  assert.equal(new Outbox("o", { storages: [s] }).size, 0);
  s.setItem("o", JSON.stringify({ a: 1 }));
  assert.equal(new Outbox("o", { storages: [s] }).size, 0);
  s.setItem("o", JSON.stringify([null, 3, item(1)]));
  assert.equal(new Outbox("o", { storages: [s] }).size, 1);
  assert.equal(new Outbox("o", { storages: [new BlockedStorage()] }).size, 0);
});

test("a kept value is read from memory first", () => {
  const k = new Kept("v", { storages: [new RefusingStorage()] });
  assert.equal(k.read("none"), "none");
  assert.equal(k.write({ a: 1 }), false);
  assert.deepEqual(k.read(null), { a: 1 });
  k.clear();
  assert.equal(k.read("gone"), "gone");
});
