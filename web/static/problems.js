// What the page does when it cannot go on by itself: it tells the server (bounded: a
// few reports a session, each cut short), and shows a screen that explains, with a
// reference the researcher can find in the server's log and the study's monitor.

import { request } from "./net.js";

// Reports one page sends at most (each screen it could not get past, each retry after).
export const MAX_REPORTS = 10;
export const MAX_DETAIL = 400;

/** A reference a person can read out: 8 characters without look-alikes, in two groups. */
export function newReference(random = (n) => crypto.getRandomValues(new Uint8Array(n))) {
  const alphabet = "ABCDEFGHJKMNPQRSTVWXYZ23456789";
  const chars = Array.from(random(8), (b) => alphabet[b % alphabet.length]);
  return `${chars.slice(0, 4).join("")}-${chars.slice(4).join("")}`;
}

let sent = 0;
/** Posts a problem report (never throws, never waits long: the screen does not depend on
 * it). `false` when it was not sent (over the page's own bound, or the server away). */
export async function report(slug, { reference, kind, detail = "", trialKey = "", token = "" }) {
  if (sent >= MAX_REPORTS) return false;
  sent += 1;
  try {
    const r = await request(`/api/s/${encodeURIComponent(slug)}/problems`, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ reference, kind, detail: String(detail).slice(0, MAX_DETAIL), trial_key: trialKey, token: token || null }),
    });
    return r.ok;
  } catch {
    return false;
  }
}

/** What an error or a rejection says, short. */
export function describe(e) {
  if (!e) return "unknown error";
  if (e instanceof Error) return `${e.name}: ${e.message}${e.stack ? ` @ ${String(e.stack).split("\n").slice(1, 3).join(" | ").trim()}` : ""}`;
  if (typeof e === "string") return e;
  try { return JSON.stringify(e); } catch { return String(e); }
}
