// Every answer is kept until the server has it: in memory first (so that nothing a
// browser refuses can lose it while the tab is open), mirrored to localStorage when it
// takes it, else to sessionStorage (which private modes often still allow), so that a
// reload finds it. When neither takes it, `onUnkept` is told once: the page then says
// "keep this tab open until the end", and the study still finishes in this tab.

/** The browser's storages, in the order they are tried (either may be absent, or throw
 * on access when blocked). */
export function browserStorages() {
  const out = [];
  for (const name of ["localStorage", "sessionStorage"]) {
    try { if (globalThis[name]) out.push(globalThis[name]); } catch { /* blocked */ }
  }
  return out;
}

/** One JSON value under `key`: memory first, mirrored to the first storage that takes
 * it (and removed from the later ones, which would otherwise hold a stale copy). */
export class Kept {
  constructor(key, { storages = browserStorages(), onUnkept = () => {} } = {}) {
    this.key = key;
    this.storages = storages;
    this.onUnkept = onUnkept;
    this.loaded = false;
    this.value = undefined;
    this.mirrored = true;
  }

  /** The value: from memory once known, else from the first storage that has it. */
  read(fallback) {
    if (this.loaded) return this.value === undefined ? fallback : this.value;
    for (const s of this.storages) {
      try {
        const text = s.getItem(this.key);
        if (text !== null && text !== undefined) {
          this.value = JSON.parse(text);
          this.loaded = true;
          return this.value;
        }
      } catch { /* unreadable there: the next one */ }
    }
    return fallback;
  }

  /** Keeps `value` (always, in memory); `true` when a storage took it too. */
  write(value) {
    this.value = value;
    this.loaded = true;
    const text = JSON.stringify(value);
    for (let i = 0; i < this.storages.length; i++) {
      try {
        this.storages[i].setItem(this.key, text);
        for (const later of this.storages.slice(i + 1)) {
          try { later.removeItem(this.key); } catch { /* nothing to remove */ }
        }
        this.mirrored = true;
        return true;
      } catch { /* refused (quota, private mode, blocked): the next one */ }
    }
    if (this.mirrored) this.onUnkept();
    this.mirrored = false;
    return false;
  }

  clear() {
    this.value = undefined;
    this.loaded = true;
    for (const s of this.storages) {
      try { s.removeItem(this.key); } catch { /* nothing there */ }
    }
  }
}

/** The answers not yet acknowledged, in the order given. */
export class Outbox {
  constructor(key, options) {
    this.kept = new Kept(key, options);
    const stored = this.kept.read([]);
    this.items = Array.isArray(stored) ? stored.filter((x) => x && typeof x.idempotency_key === "string") : [];
  }

  all() { return [...this.items]; }
  get size() { return this.items.length; }
  first() { return this.items[0]; }
  has(trialKey) { return this.items.some((x) => x.trial_key === trialKey); }

  add(item) {
    this.items.push(item);
    this.kept.write(this.items);
  }

  remove(idempotencyKey) {
    this.items = this.items.filter((x) => x.idempotency_key !== idempotencyKey);
    this.kept.write(this.items);
  }
}
