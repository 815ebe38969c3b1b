/** Keyboard shortcuts of the label page. */

export type Action = "left" | "right" | "equal" | "skip" | "playpause" | "undo";

export const SHORTCUTS: ReadonlyArray<{ keys: string; action: Action; label: string }> = [
  { keys: "←", action: "left", label: "Left better" },
  { keys: "→", action: "right", label: "Right better" },
  { keys: "↑ or =", action: "equal", label: "Equal" },
  { keys: "↓", action: "skip", label: "Can't tell" },
  { keys: "Space", action: "playpause", label: "Play / pause" },
  { keys: "Z", action: "undo", label: "Undo last answer" },
];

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

export function isAnswer(a: Action): a is "left" | "right" | "equal" | "skip" {
  return a === "left" || a === "right" || a === "equal" || a === "skip";
}
