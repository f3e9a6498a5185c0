// Text rules the page shares with the server, and the words it shows that depend on the
// device (touch, or a mouse and keyboard), from the catalogue (i18n.js).

import { t } from "./i18n.js";

/** A part's name, in the participant's language. */
export function partName(part) { return t(`part-${part}`); }

/** A part's instructions, for a touch device or for a mouse and keyboard. */
export function instructionsText(part, touch) {
  const known = ["shape", "depth", "text"].includes(part) ? part : "text";
  return t(`instructions-${known}-${touch ? "touch" : "keys"}`);
}

/** The depth question under the picture. */
export function depthQuestion() { return t("depth-question"); }
