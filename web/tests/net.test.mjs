// The retry rule (web/static/net.js): waits double to a cap, a wait the server asks for
// is kept, and a wait that no answer ends has an end: GaveUp after a bounded number of
// unexplained failures, or after GIVE_UP_MS whatever they were.
import test from "node:test";
import assert from "node:assert/strict";
import { GIVE_UP_FAILURES, GIVE_UP_MS, GaveUp, RETRY_MAX_MS, busy, connectionLost, nextWait, onConnection, retrying } from "../static/net.js";

/** A clock the waits advance, and a record of each wait. */
function clock() {
  const c = { t: 0, waits: [] };
  c.now = () => c.t;
  c.wait = async (ms) => { c.waits.push(ms); c.t += ms; };
  return c;
}
const answer = (status, retryAfter) => ({ status, headers: { get: (h) => (h === "Retry-After" ? retryAfter ?? null : null) } });

test("waits double up to the cap", () => {
  assert.equal(nextWait(500), 1000);
  assert.equal(nextWait(4000), RETRY_MAX_MS);
  assert.equal(nextWait(RETRY_MAX_MS), RETRY_MAX_MS);
});

test("busy reads Retry-After from 429 and 503 only", () => {
  assert.equal(busy(answer(503, "2")), 2000);
  assert.equal(busy(answer(429, "1")), 1000);
  assert.equal(busy(answer(503, null)), 0, "a 503 without it is an outage");
  assert.equal(busy(answer(502, "5")), 0);
  assert.equal(busy(answer(503, "soon")), 0);
  assert.equal(busy(answer(503, "0")), 0);
});

test("a value ends the retries, after the waits the rule gives", async () => {
  const c = clock();
  let calls = 0;
  const v = await retrying(async () => (++calls < 5 ? { down: true } : { value: 42 }), { first: 500, wait: c.wait, now: c.now });
  assert.equal(v, 42);
  assert.deepEqual(c.waits, [500, 1000, 2000, 4000]);
});

test("a wait the server asks for is kept", async () => {
  const c = clock();
  let calls = 0;
  await retrying(async () => (++calls < 3 ? { retry: "busy", after: 3000, busy: true } : { value: 1 }), { first: 500, wait: c.wait, now: c.now });
  assert.deepEqual(c.waits, [3000, 3000]);
});

test("unexplained failures give up after GIVE_UP_FAILURES", async () => {
  const c = clock();
  let calls = 0;
  await assert.rejects(
    retrying(async () => { calls++; return { retry: "cannot be loaded", after: 10 }; },
      { wait: c.wait, now: c.now, giveUp: { failures: GIVE_UP_FAILURES, ms: GIVE_UP_MS } }),
    (e) => e instanceof GaveUp && e.failures === GIVE_UP_FAILURES && e.message === "cannot be loaded");
  assert.equal(calls, GIVE_UP_FAILURES);
});

test("a queue that never empties, or an outage, gives up after GIVE_UP_MS", async () => {
  for (const outcome of [{ retry: "Preparing the picture…", after: 1000, busy: true }, { down: true }]) {
    const c = clock();
    let calls = 0;
    await assert.rejects(
      retrying(async () => { calls++; return outcome; }, { wait: c.wait, now: c.now, giveUp: { failures: GIVE_UP_FAILURES, ms: GIVE_UP_MS } }),
      (e) => e instanceof GaveUp && e.ms >= GIVE_UP_MS && e.ms < GIVE_UP_MS + RETRY_MAX_MS + 1);
    assert.ok(calls > GIVE_UP_FAILURES, "busy answers and outages are not counted as failures");
  }
  assert.equal(connectionLost(), false, "a request given up on no longer counts as an outage");
});

test("without giveUp a request retries for as long as it takes", async () => {
  const c = clock();
  let calls = 0;
  const v = await retrying(async () => (++calls < 200 ? { retry: "x" } : { value: "ok" }), { wait: c.wait, now: c.now });
  assert.equal(v, "ok");
});

test("an outage is heard while it lasts, and its end", async () => {
  const heard = [];
  const stop = onConnection((lost) => heard.push(lost));
  const c = clock();
  let calls = 0;
  await retrying(async () => { calls++; if (calls === 1) throw new TypeError("fetch failed"); return calls < 3 ? { down: true } : { value: 0 }; },
    { wait: c.wait, now: c.now });
  stop();
  assert.deepEqual(heard, [true, false], "one outage, told once when it starts and once when it ends");
});
