// The dashboard's few scripts (everything works without them): an exclusion, and
// applying the exclusion rules, ask for confirmation, and the study's monitor refreshes
// itself.

// Excluding takes a participant out of every analysis: confirm it, with its reason.
function guardExclusions(root) {
  for (const form of root.querySelectorAll("form.exclusion")) {
    form.addEventListener("submit", (e) => {
      const reason = form.querySelector("input[name=reason]");
      if (!reason) return; // restoring needs no confirmation
      if (!reason.value.trim()) { e.preventDefault(); reason.focus(); return; }
      const who = form.dataset.participant;
      if (!window.confirm(`Exclude participant ${who} from the analysis?\n\nReason: ${reason.value.trim()}\n\nTheir data are kept, marked excluded, and can be restored.`)) {
        e.preventDefault();
      }
    });
  }
}

// Replaces the monitor with a fresh copy of itself every `data-refresh` seconds, unless
// the experimenter is typing a reason there (nothing they typed is thrown away).
function refreshMonitor() {
  const monitor = document.getElementById("monitor");
  if (!monitor) return;
  const seconds = Number(monitor.dataset.refresh) || 15;
  setInterval(async () => {
    const current = document.getElementById("monitor");
    const busy = [...current.querySelectorAll("input[name=reason]")].some((i) => i.value || i === document.activeElement);
    if (busy || document.hidden) return;
    try {
      const r = await fetch(location.pathname, { headers: { Accept: "text/html" }, cache: "no-store" });
      if (!r.ok) return;
      const fresh = new DOMParser().parseFromString(await r.text(), "text/html").getElementById("monitor");
      if (!fresh) return;
      current.replaceWith(fresh);
      guardExclusions(fresh);
    } catch { /* offline: try again next time */ }
  }, seconds * 1000);
}

// Applying the exclusion rules excludes everyone they name who is no longer taking part
// and was not restored by an experimenter: confirm it too.
function guardRules() {
  const form = document.getElementById("apply-form");
  if (!form) return;
  form.addEventListener("submit", (e) => {
    const n = Number(form.dataset.count);
    if (!window.confirm(`Exclude ${n === 1 ? "1 participant" : `${n} participants`} from the analysis? The rules name ${n === 1 ? "them" : "each"}; ${n === 1 ? "they are" : "each is"} no longer taking part and was not restored by an experimenter.\n\n` +
      "Each keeps their data, marked excluded with the rules' reason, and can be restored on the study's page.")) {
      e.preventDefault();
    }
  });
}

guardExclusions(document);
guardRules();
refreshMonitor();
