// Requests that must get through, and the one retry rule they share. No DOM here but
// the window's online and visibility events (absent under node, where the tests run).

// Waits double from `first` up to RETRY_MAX_MS; a wait for an outage ends at once when
// the browser comes back online or the page becomes visible again, and when a probe
// (about once a second, only during an outage) finds the server answering again. A wait
// the server asked for (Retry-After: it is busy, not gone) is kept.
export const RETRY_MAX_MS = 5000;
export const PROBE_MS = 1000;
// No request may hang: a network that drops packets silently fails it after this.
export const REQUEST_TIMEOUT_MS = 15000;
// A wait a person can meet has an end: a request that is given up on (`giveUp`) stops
// after this many failures that no waiting explains (a 4xx, a damaged picture), or
// after this long whatever the failures were (a queue that never empties, an outage).
export const GIVE_UP_FAILURES = 8;
export const GIVE_UP_MS = 60000;

/** The wait after `wait`: doubled, at most RETRY_MAX_MS. */
export function nextWait(wait) { return Math.min(wait * 2, RETRY_MAX_MS); }

/** Whether an answer means "busy, come back after Retry-After" (our server's 429 and
 * 503 carry one) rather than "down" (a proxy's 502/504, or a 503 without it): the wait
 * asked for, in ms, or 0. */
export function busy(r) {
  const after = Number(r.headers.get("Retry-After"));
  return (r.status === 429 || r.status === 503) && after > 0 ? after * 1000 : 0;
}

const sleepers = new Set();
export function sleep(ms, wakeable = true) {
  return new Promise((ok) => {
    const done = () => { clearTimeout(timer); sleepers.delete(done); ok(); };
    const timer = setTimeout(done, ms);
    if (wakeable) sleepers.add(done);
  });
}
export function wakeAll() { for (const done of [...sleepers]) done(); }
if (typeof window !== "undefined") {
  window.addEventListener("online", wakeAll);
  document.addEventListener("visibilitychange", () => { if (!document.hidden) wakeAll(); });
}

function timeoutSignal() {
  if (AbortSignal.timeout) return AbortSignal.timeout(REQUEST_TIMEOUT_MS);
  const c = new AbortController();
  setTimeout(() => c.abort(), REQUEST_TIMEOUT_MS);
  return c.signal;
}
export function request(url, options = {}) { return fetch(url, { ...options, signal: timeoutSignal() }); }

// The connection: lost while any request (each `retrying` call is one) cannot reach the
// server, back once every one of them has got through. Listeners hear each change (the
// outage banner, and the trial clock, which does not count a trial shown meanwhile).
const unreachable = new Set();
const listeners = new Set();
let probing = false;
export function onConnection(listener) { listeners.add(listener); return () => listeners.delete(listener); }
export function connectionLost() { return unreachable.size > 0; }
function outage(source, on) {
  const before = unreachable.size > 0;
  if (on) unreachable.add(source); else unreachable.delete(source);
  const lost = unreachable.size > 0;
  if (lost !== before) for (const f of [...listeners]) f(lost);
  if (lost) probe();
}
async function probe() {
  if (probing || typeof window === "undefined") return;
  probing = true;
  try {
    while (unreachable.size > 0) {
      await new Promise((ok) => setTimeout(ok, PROBE_MS));
      try {
        const r = await request("/static/study.css", { method: "HEAD", cache: "no-store" });
        if (r.ok) wakeAll();
      } catch { /* still down */ }
    }
  } finally { probing = false; }
}

/** A request given up on: `message` says what kept failing (for the console and the
 * problem report, in English); `reason`, a word the page maps to the participant's
 * language (`unreachable` for an outage, else what the attempt said). */
export class GaveUp extends Error {
  constructor(message, failures, ms, reason = "") {
    super(message || "the study server did not answer");
    this.name = "GaveUp";
    this.failures = failures;
    this.ms = ms;
    this.reason = reason;
  }
}

let sources = 0;
/**
 * Calls `attempt` until it settles the matter: it returns `{ value }` to finish,
 * `{ retry: message, after: ms }` to try again later while the server is busy or unable
 * (no outage; `busy: true` when waiting explains it, as for a render in its queue;
 * `reason`, a word for GaveUp), or
 * `{ down: true }` when the server did not answer (an outage). A network error or a
 * timeout is an outage. `say` hears each retry's message. With `giveUp`
 * (`{ failures, ms }`), it throws GaveUp after that many unexplained failures or that
 * long. `wait` and `now` are the clock (replaced in tests).
 */
export async function retrying(attempt, { first = 500, say = () => {}, giveUp = null, wait: pause = sleep, now = () => performance.now() } = {}) {
  const source = ++sources;
  const started = now();
  let failures = 0;
  try {
    for (let wait = first; ; wait = nextWait(wait)) {
      let outcome;
      try { outcome = await attempt(); } catch { outcome = { down: true }; }
      if ("value" in outcome) return outcome.value;
      if (!outcome.down && !outcome.busy) failures += 1;
      outage(source, !!outcome.down);
      say(outcome.retry || "");
      const spent = now() - started;
      if (giveUp && (failures >= giveUp.failures || spent >= giveUp.ms)) {
        throw new GaveUp(outcome.retry || (outcome.down ? "the study server could not be reached" : ""), failures, spent,
          outcome.reason || (outcome.down ? "unreachable" : ""));
      }
      if (outcome.after) await pause(Math.max(wait, outcome.after), false);
      else await pause(wait, true);
    }
  } finally { outage(source, false); }
}

/** A POST whose answer is not a server error (retried until it is not). With
 * `tooMany`, a 429 is an answer too (a limit a person should hear of, not wait out).
 * With `giveUp` (as for `retrying`), it throws GaveUp rather than wait for ever. */
export function post(path, body, { tooMany = false, giveUp = null } = {}) {
  return retrying(async () => {
    const r = await request(path, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    if (tooMany && r.status === 429) return { value: r };
    if (r.status < 500 && r.status !== 429 && r.status !== 408) return { value: r };
    const after = busy(r);
    return after ? { retry: "busy", after, busy: true } : { down: true };
  }, { giveUp });
}

/** A GET of JSON: `{ value }` on 2xx, `{ error: status, code, message }` on a 4xx (the
 * server's `code` and its English `error`, see `problemOf`), retried otherwise. */
export function getJson(path) {
  return retrying(async () => {
    const r = await request(path);
    if (r.ok) return { value: await r.json() };
    if (r.status < 500 && r.status !== 429 && r.status !== 408) {
      const { code, message } = await problemOf(r);
      return { value: { error: r.status, code, message } };
    }
    const after = busy(r);
    return after ? { retry: "busy", after, busy: true } : { down: true };
  });
}

/** A GET of text (the page's message catalogue), retried as `getJson` is; a 4xx is
 * retried too (a deploy in progress), and the wait has an end: GaveUp. */
export function getText(path) {
  return retrying(async () => {
    const r = await request(path);
    if (r.ok) return { value: await r.text() };
    if (r.status < 500 && r.status !== 429 && r.status !== 408) return { retry: `${path} answered ${r.status}`, after: 2000 };
    const after = busy(r);
    return after ? { retry: "busy", after, busy: true } : { down: true };
  }, { first: 1000, giveUp: { failures: GIVE_UP_FAILURES, ms: GIVE_UP_MS } });
}

/** What a refusal says: the server's `code` (what the page maps to the participant's
 * language) and its `error` (English: for the console and problem reports only, never
 * shown as it is). Reads the body, once. */
export async function problemOf(r) {
  try {
    const b = await r.json();
    return { code: (b && typeof b.code === "string" && b.code) || "", message: (b && b.error) || "" };
  } catch { return { code: "", message: "" }; }
}

/** The `error` of a JSON answer, or "" (English: for logs, not for the participant). */
export async function errorOf(r) {
  return (await problemOf(r)).message;
}

/** A random id: the idempotency key of an answer, the join key of a consent. */
export function randomId() {
  if (globalThis.crypto && crypto.randomUUID) return crypto.randomUUID();
  return Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, "0")).join("");
}
