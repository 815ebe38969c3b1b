/** Keyboard shortcuts of the label page. */

export type Action = "left" | "right" | "equal" | "skip" | "playpause" | "undo";
export type Answer = "left" | "right" | "equal" | "skip";

export const SHORTCUTS: ReadonlyArray<{ keys: string; action: Action; label: string }> = [
  { keys: "←", action: "left", label: "Left better" },
  { keys: "→", action: "right", label: "Right better" },
  { keys: "↑ or =", action: "equal", label: "Equal" },
  { keys: "↓", action: "skip", label: "Can't tell" },
  { keys: "Space", action: "playpause", label: "Play / pause" },
  { keys: "Z", action: "undo", label: "Undo last answer" },
];

export const ANSWER_LABEL: Readonly<Record<Answer, string>> = Object.fromEntries(
  SHORTCUTS.filter((s) => isAnswer(s.action)).map((s) => [s.action, s.label]),
) as Record<Answer, string>;

export function actionForKey(key: string, modifiers = false): Action | null {
  if (modifiers) return null; // leave browser shortcuts (Ctrl+Z, Alt+arrows) alone
  switch (key) {
    case "ArrowLeft":
      return "left";
    case "ArrowRight":
      return "right";
    case "ArrowUp":
    case "=":
      return "equal";
    case "ArrowDown":
      return "skip";
    case " ":
    case "Spacebar":
      return "playpause";
    case "z":
    case "Z":
      return "undo";
    default:
      return null;
  }
}

export function isAnswer(a: Action): a is Answer {
  return a === "left" || a === "right" || a === "equal" || a === "skip";
}

/** What has focus when a key is pressed: a field one types into, an element that a key would
 * activate (a button, a checkbox, a summary), or anything else (a range, a select, the page). */
export type Focus = "text" | "activatable" | "other";

export function focusOf(el: Element | null): Focus {
  if (!el) return "other";
  if (el instanceof HTMLElement && el.isContentEditable) return "text";
  const tag = el.tagName;
  if (tag === "TEXTAREA") return "text";
  if (tag === "INPUT") {
    const type = (el as HTMLInputElement).type;
    if (type === "checkbox" || type === "radio" || type === "button" || type === "submit") return "activatable";
    return type === "range" ? "other" : "text";
  }
  if (tag === "BUTTON" || tag === "SUMMARY" || tag === "A") return "activatable";
  return "other";
}

/** What a key press does on the label page, whatever has focus. A shortcut wins over the
 * focused control (a range, a select or a checkbox would otherwise take the arrows and Space);
 * text fields keep their typing; Enter and Space never activate a focused button, so a
 * clicked answer button cannot answer the next pair too. */
export function keyDecision(key: string, modifiers: boolean, focus: Focus): { action: Action | null; block: boolean } {
  if (modifiers || focus === "text") return { action: null, block: false };
  const action = actionForKey(key);
  if (action) return { action, block: true };
  return { action: null, block: key === "Enter" && focus === "activatable" };
}
