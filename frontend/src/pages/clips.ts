/** The label page's stage: the query's k clips in one grid (2 side by side, 3–4 as 2 × 2, 5–6 in
 * three columns; 2 columns on a phone), with what each kind of answer needs on the clips
 * themselves: a rank badge and a click target for a ranking, a row of scores for a rating. */

import { h } from "../dom";
import { RankingDraft, RatingDraft } from "../logic/drafts";
import type { Mode } from "../logic/keys";

export const MAX_CLIPS = 6;

export interface StageHandlers {
  /** A ranking's clip was clicked: place it next. */
  pick(clip: number): void;
  /** A rating's score was clicked. */
  score(clip: number, score: number): void;
  /** A rating's clip took the keyboard focus (Tab). */
  select(clip: number): void;
}

interface ClipView {
  box: HTMLElement;
  video: HTMLVideoElement;
  badge: HTMLElement;
  group: HTMLElement | null; // a rating's focusable score group
  scores: HTMLButtonElement[];
}

const video = (id: string) => h("video", { id, muted: true, playsinline: true, preload: "auto" });

/** The clip's name on the page: Left and Right for a pair, numbers (the ranking keys) otherwise. */
export function clipName(mode: Mode, clip: number): string {
  if (mode.kind === "preference") return clip === 0 ? "Left" : "Right";
  return `Clip ${clip + 1}`;
}

export class ClipStage {
  readonly el: HTMLElement;
  /** Hidden videos the next query's clips load into while this one plays. */
  readonly preload: HTMLVideoElement[];
  private views: ClipView[] = [];
  private shape = "";

  constructor(
    private waiting: HTMLElement,
    private handlers: StageHandlers,
  ) {
    this.el = h("div", { class: "stage", id: "stage" });
    this.preload = Array.from({ length: MAX_CLIPS }, (_, i) => video(i < 2 ? ["pre-left", "pre-right"][i] : `pre-${i}`));
  }

  get videos(): HTMLVideoElement[] {
    return this.views.map((v) => v.video);
  }

  get boxes(): HTMLElement[] {
    return this.views.map((v) => v.box);
  }

  /** Lays the stage out for a mode; the clips' elements are kept while the shape stays the same
   * (no flicker between queries). Returns whether they were made anew. */
  layout(mode: Mode, clips: number, scale: readonly string[]): boolean {
    const shape = `${mode.kind}:${clips}`;
    if (shape === this.shape) return false;
    this.shape = shape;
    this.views = Array.from({ length: clips }, (_, i) => this.clipView(mode, i, scale));
    this.el.dataset.clips = String(clips);
    this.el.dataset.kind = mode.kind;
    this.el.replaceChildren(...this.views.map((v) => v.box), this.waiting);
    return true;
  }

  private clipView(mode: Mode, i: number, scale: readonly string[]): ClipView {
    const pair = mode.kind === "preference";
    const v = video(pair ? ["clip-left", "clip-right"][i] : `clip-${i}`);
    const name = clipName(mode, i);
    const badge = h("span", { class: "badge", id: `badge-${i}`, hidden: true });
    const box = h("div", { class: "clip-box", id: `box-${i}` }, v, h("span", { class: "tag" }, name), badge);
    let group: HTMLElement | null = null;
    const scores: HTMLButtonElement[] = [];
    if (mode.kind === "ranking") {
      // A click target over the clip, out of the Tab order like every answer (its key is its number).
      box.append(h("button", { class: "answer pick", id: `pick-${i}`, tabindex: -1, "aria-keyshortcuts": String(i + 1),
        "aria-label": `${name}: place next`, onmousedown: (e: Event) => e.preventDefault(),
        onclick: () => this.handlers.pick(i) }));
    } else if (mode.kind === "rating") {
      for (let s = 1; s <= scale.length; s++) {
        scores.push(h("button", { class: "answer score", id: `score-${i}-${s}`, tabindex: -1, "aria-pressed": "false",
          "aria-label": `${name}: ${s} (${scale[s - 1]})`, title: scale[s - 1],
          onmousedown: (e: Event) => e.preventDefault(), onclick: () => this.handlers.score(i, s) }, String(s)));
      }
      // The group is what Tab reaches: one stop per clip, whose score the number keys then set.
      group = h("div", { class: "scores", id: `scores-${i}`, role: "group", tabindex: 0,
        "aria-label": `${name} score, keys 1 to ${scale.length}` }, ...scores);
      group.addEventListener("focus", () => this.handlers.select(i));
      box.append(group);
    }
    return { box, video: v, badge, group, scores };
  }

  /** Shows a draft on the clips: rank badges, or scores and the selected clip. */
  render(draft: RankingDraft | RatingDraft | null, scale: readonly string[]): void {
    this.views.forEach((v, i) => {
      if (draft instanceof RankingDraft) {
        const rank = draft.rankOf(i);
        v.badge.hidden = rank === null;
        v.badge.textContent = rank === null ? "" : `${draft.tied(i) ? "=" : ""}${rank}`;
        v.box.classList.toggle("placed", rank !== null);
      } else if (draft instanceof RatingDraft) {
        const s = draft.scores[i];
        v.badge.hidden = s === null;
        v.badge.textContent = s === null ? "" : `${s} · ${scale[s - 1]}`;
        v.scores.forEach((b, j) => b.setAttribute("aria-pressed", String(s === j + 1)));
        v.box.classList.toggle("selected", draft.selected === i);
        if (draft.selected === i) v.box.setAttribute("aria-current", "true");
        else v.box.removeAttribute("aria-current");
      } else {
        v.badge.hidden = true;
        v.box.classList.remove("placed", "selected");
      }
    });
  }

  /** Moves the keyboard focus to the selected clip's scores when it is on another clip's (so Tab
   * and the arrows keep one place); focus elsewhere stays where it is. */
  follow(draft: RatingDraft): void {
    const onGroup = this.views.some((v) => v.group !== null && v.group === document.activeElement);
    if (onGroup) this.views[draft.selected]?.group?.focus();
  }

  setDisabled(disabled: boolean): void {
    for (const v of this.views) for (const b of v.scores) b.disabled = disabled;
    for (const b of this.el.querySelectorAll<HTMLButtonElement>("button.pick")) b.disabled = disabled;
  }
}
