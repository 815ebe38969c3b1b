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

/** What has focus when a key is pressed: a field one types into, an answer button, an element
 * that Enter or Space activates (a button, a link, a checkbox, a summary), or anything else (a
 * range, a video, the page). */
export type Focus = "text" | "answer" | "activatable" | "other";

export function focusOf(el: Element | null): Focus {
  if (!el) return "other";
  if (el instanceof HTMLElement && el.isContentEditable) return "text";
  const tag = el.tagName;
  if (tag === "TEXTAREA" || tag === "SELECT") return "text";
  if (el.classList.contains("answer")) return "answer";
  if (tag === "INPUT") {
    const type = (el as HTMLInputElement).type;
    if (type === "checkbox" || type === "radio" || type === "button" || type === "submit") return "activatable";
    return type === "range" ? "other" : "text";
  }
  if (tag === "BUTTON" || tag === "SUMMARY" || tag === "A") return "activatable";
  return "other";
}

/** What a key press does on the label page. The answer keys (arrows, =) and Z are global: they
 * win over whatever control has focus (a range or a checkbox would otherwise take them). A focused
 * button, link, checkbox or summary does what it says on Enter and Space (WCAG 2.1.1); elsewhere
 * Space plays or pauses. Enter never answers: on an answer button it does nothing, so a clicked
 * (or tabbed-to) answer cannot answer the next pair too. Text fields keep their typing. */
export function keyDecision(key: string, modifiers: boolean, focus: Focus): { action: Action | null; block: boolean } {
  if (modifiers || focus === "text") return { action: null, block: false };
  const action = actionForKey(key);
  const enter = key === "Enter";
  if (focus === "answer" && enter) return { action: null, block: true };
  if (action === "playpause" && focus === "activatable") return { action: null, block: false };
  if (action) return { action, block: true };
  return { action: null, block: false };
}
