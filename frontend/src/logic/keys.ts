/** Keyboard shortcuts of the label page, per kind of query. */

/** The four answers to a pair (a preference); "skip" (can't tell) answers every kind. */
export type Answer = "left" | "right" | "equal" | "skip";
/** A digit key: in a ranking the clip placed next, in a rating the score of the selected clip. */
export type Digit = "1" | "2" | "3" | "4" | "5" | "6";
export type Action = Answer | Digit | "tie" | "back" | "prev" | "next" | "playpause" | "undo";

/** What the page asks, which decides what the keys mean. */
export type Mode =
  | { kind: "preference" }
  | { kind: "ranking"; clips: number }
  | { kind: "rating"; clips: number; scale: number };

export const PAIR: Mode = { kind: "preference" };

export interface Shortcut {
  keys: string;
  action: Action;
  label: string;
}

const COMMON: ReadonlyArray<Shortcut> = [
  { keys: "Space", action: "playpause", label: "Play / pause" },
  { keys: "Z", action: "undo", label: "Undo last answer" },
];
const CANT_TELL: Shortcut = { keys: "↓", action: "skip", label: "Can't tell" };
const BACK: Shortcut = { keys: "Backspace", action: "back", label: "Take back the last step" };

/** The shortcuts of a mode, as the page lists them: the one table the keys are read from. */
export function shortcutsFor(mode: Mode): ReadonlyArray<Shortcut> {
  switch (mode.kind) {
    case "preference":
      return [
        { keys: "←", action: "left", label: "Left better" },
        { keys: "→", action: "right", label: "Right better" },
        { keys: "↑ or =", action: "equal", label: "Equal" },
        CANT_TELL,
        ...COMMON,
      ];
    case "ranking":
      return [
        { keys: `1–${mode.clips}`, action: "1", label: "Next best clip" },
        { keys: "=", action: "tie", label: "Tie the next clip with the previous" },
        BACK,
        CANT_TELL,
        ...COMMON,
      ];
    case "rating":
      return [
        { keys: `1–${mode.scale}`, action: "1", label: "Score the selected clip" },
        { keys: "← → or Tab", action: "next", label: "Select another clip" },
        BACK,
        CANT_TELL,
        ...COMMON,
      ];
  }
}

export const SHORTCUTS = shortcutsFor(PAIR);

export const ANSWER_LABEL: Readonly<Record<Answer, string>> = {
  left: "Left better",
  right: "Right better",
  equal: "Equal",
  skip: "Can't tell",
};

const digitUpTo = (key: string, n: number): Digit | null =>
  /^[1-6]$/.test(key) && Number(key) <= n ? (key as Digit) : null;

export function actionForKey(key: string, modifiers = false, mode: Mode = PAIR): Action | null {
  if (modifiers) return null; // leave browser shortcuts (Ctrl+Z, Alt+arrows) alone
  switch (key) {
    case " ":
    case "Spacebar":
      return "playpause";
    case "z":
    case "Z":
      return "undo";
    case "ArrowDown":
      return "skip";
  }
  switch (mode.kind) {
    case "preference":
      if (key === "ArrowLeft") return "left";
      if (key === "ArrowRight") return "right";
      if (key === "ArrowUp" || key === "=") return "equal";
      return null;
    case "ranking":
      if (key === "=") return "tie";
      if (key === "Backspace") return "back";
      return digitUpTo(key, mode.clips);
    case "rating":
      if (key === "ArrowLeft") return "prev";
      if (key === "ArrowRight") return "next";
      if (key === "Backspace") return "back";
      return digitUpTo(key, mode.scale);
  }
}

export function isAnswer(a: Action): a is Answer {
  return a === "left" || a === "right" || a === "equal" || a === "skip";
}

export function isDigit(a: Action): a is Digit {
  return /^[1-6]$/.test(a);
}

/** What has focus when a key is pressed: a field one types into, an answer button, an element
 * that Enter or Space activates (a button, a link, a checkbox, a summary), or anything else (a
 * range, a video, a clip's score group, the page). */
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

/** What a key press does on the label page. The answer keys (arrows, =, digits, Backspace) and Z
 * are global: they win over whatever control has focus (a range or a checkbox would otherwise
 * take them). A focused button, link, checkbox or summary does what it says on Enter and Space
 * (WCAG 2.1.1); elsewhere Space plays or pauses. Enter never answers: on an answer button it does
 * nothing, so a clicked (or tabbed-to) answer cannot answer the next query too. Text fields keep
 * their typing. */
export function keyDecision(
  key: string,
  modifiers: boolean,
  focus: Focus,
  mode: Mode = PAIR,
): { action: Action | null; block: boolean } {
  if (modifiers || focus === "text") return { action: null, block: false };
  const action = actionForKey(key, false, mode);
  const enter = key === "Enter";
  if (focus === "answer" && enter) return { action: null, block: true };
  if (action === "playpause" && focus === "activatable") return { action: null, block: false };
  if (action) return { action, block: true };
  return { action: null, block: false };
}
