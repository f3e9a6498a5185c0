// Text rules the page shares with the server, and the words it shows that depend on the
// device (touch, or a mouse and keyboard).

/** A server message as a sentence for a participant: capitalised, with a full stop
 * unless it ends with one. The server's rule (`participant::sentence`) is the one: both
 * are tested against web/tests/sentence-cases.json. */
export function sentence(m) {
  if (!m) return "";
  const chars = [...m];
  const s = chars[0].toUpperCase() + chars.slice(1).join("");
  return s.endsWith(".") ? s : `${s}.`;
}

/** As the server compares typed text (scoring::normalise_text): outer whitespace gone,
 * inner runs one space, lower case. */
export function normalised(t) { return (t || "").split(/\s+/).filter(Boolean).join(" ").toLowerCase(); }

export const PART_NAMES = { shape: "Shape", depth: "Depth", text: "Text" };

/** A part's instructions, for a touch device or for a mouse and keyboard. */
export function instructionsText(part, touch) {
  if (part === "shape") {
    return touch
      ? "A small gauge (a disk with a needle) sits on the object's surface. Turn it until the disk lies flat on the " +
        "surface and the needle sticks straight out of it, like a pin pushed into the surface. Put your finger inside " +
        "the dashed ring around the gauge and drag; the enlarged gauge in the corner shows the same orientation. " +
        "Tap Confirm when it fits."
      : "A small gauge (a disk with a needle) sits on the object's surface. Turn it until the disk lies flat on the " +
        "surface and the needle sticks straight out of it, like a pin pushed into the surface. Drag on the gauge with " +
        "the mouse, or use the arrow keys; the enlarged gauge in the corner shows the same orientation. Press Confirm " +
        "(or Enter) when it fits.";
  }
  if (part === "depth") {
    return "Two labels are placed in or near the object. Decide which of the two is closer to the object's surface: " +
      "the one whose middle is a shorter distance from the surface, looking straight into the picture, whether it " +
      `is in front of the surface or behind it. ${touch ? "Tap its button." : "Choose its button (or press 1 or 2)."}`;
  }
  return touch
    ? "A word is written on the object. Type it and tap Confirm. If you cannot read it, choose “I can't read it”."
    : "A word is written on the object. Type it and press Confirm (or Enter). If you cannot read it, choose " +
      "“I can't read it”.";
}

/** The depth question under the picture. */
export const DEPTH_QUESTION = "Which label is closer to the object's surface (in front of it or behind it)?";
