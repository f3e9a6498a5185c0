// What a frame's reply says, as the studio's stats table shows it: the round trip and
// the server's share, the render's stages, what the scene compiles (and so what an effect
// that is off leaves out), the layers and the image's bytes.

const ms = (v) => (Number.isFinite(v) ? `${v.toFixed(1)} ms` : "—");

/** The stats table's rows (label, value) for one frame. */
export function statsRows({ still, size, roundTrip, server, info, digest, bytes, type }) {
  const rows = [
    ["frame", `${still ? "still" : "interactive"}, ${size[0]} × ${size[1]}`],
    ["request → painted", `${roundTrip.toFixed(1)} ms`],
    ["request → encoded (server)", `${server.toFixed(1)} ms`],
    // A reply without a stage's time (an older server, a cached frame) shows a dash.
    ["render", ms(info.render_ms)],
    ["encode", ms(info.encode_ms)],
  ];
  if (Array.isArray(info.stages) && info.stages.length) {
    rows.push(["render by stage", info.stages.filter(([, ms]) => ms > 0).map(([k, ms]) => `${k} ${ms.toFixed(1)}`).join(", ") + " ms"]);
  }
  const c = info.compiled;
  if (c) {
    // What the scene compiles, and so what an effect that is off leaves out.
    const parts = [`cues: ${c.cues.length ? c.cues.join(", ") : "none (base opacity)"}`, `shading ${c.shading}`];
    if (c.colour) parts.push(`colour ${c.colour}`);
    if (c.edges) parts.push("edges");
    if (c.selective_transparency) parts.push("selective transparency");
    parts.push(c.reads_neighbours ? `reads neighbours (${c.reads_neighbours})` : "no neighbour reads");
    parts.push(c.reads_next_depth ? "reads the next depth" : "no next-depth read");
    parts.push(`${c.lights} light${c.lights === 1 ? "" : "s"}`);
    rows.push(["compiles", parts.join("; ")]);
  }
  const r = info.renderer || {};
  if (r.strategy) rows.push(["layers formed by", r.strategy + (r.strategy_note ? ` (${r.strategy_note})` : "")]);
  if (r.path) rows.push(["path", r.path + (r.path_reason ? ` (${r.path_reason})` : "")]);
  if (r.adapter) rows.push(["adapter", r.adapter.name || JSON.stringify(r.adapter)]);
  rows.push([type === "image/jpeg" ? "JPEG (a preview)" : "PNG", `${(bytes / 1024).toFixed(1)} KiB${digest ? `, SHA-256 ${digest}` : ""}`]);
  const st = info.layer_stats || {};
  if (st.rendered !== undefined) {
    rows.push(["layers", `${st.rendered} of a budget of ${st.budget}; ${st.complete ? "complete" : `the scene needs ${st.needed ?? "more than 1024"}`}`]);
  }
  return rows;
}
