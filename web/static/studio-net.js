// The studio's requests: a fetch that notices an ended session, and a JSON POST with
// the page's security token.

const studioRoot = () => document.getElementById("studio");

/** A fetch that notices an ended session (401): the page says so, with a login link,
 * instead of showing the login page's HTML as an error. */
export async function call(url, options) {
  const r = await fetch(url, options);
  // A POST hears 401; a GET is sent to the login page (and fetch follows it).
  const toLogin = r.redirected && new URL(r.url).pathname === "/admin/login";
  if (r.status === 401 || toLogin) {
    sessionEnded("Your session has ended.");
    return new Response(JSON.stringify({ error: "your session has ended: log in again" }), { status: 401 });
  }
  if (r.status === 403) {
    // Logged in again elsewhere: this page's security token is an old session's.
    const text = await r.clone().text();
    if (text.includes("security token")) sessionEnded("This page belongs to a session that has ended.");
  }
  return r;
}
function sessionEnded(why) {
  const box = document.getElementById("session-ended");
  box.firstChild.textContent = `${why} `;
  // Back here after logging in, with this state (the fragment) where it is short.
  box.querySelector("a").href = `/admin/login?next=${encodeURIComponent(location.pathname + location.hash)}`;
  box.hidden = false;
  studioRoot().dataset.sessionEnded = "1";
}
export const postJson = (url, body) => call(url, {
  method: "POST",
  headers: { "Content-Type": "application/json" },
  body: JSON.stringify({ csrf: studioRoot().dataset.csrf, ...body }),
});
