/** An answer to a query of k clips while the teacher builds it, step by step, before it is sent:
 * a ranking (clips placed best first, ties allowed) or a rating (a score per clip). Each step
 * can be taken back; the answer is complete when every clip has its place or its score. */

export type RankingResponse = { kind: "ranking"; order: number[][] };
export type RatingResponse = { kind: "rating"; scores: number[] };

export class RankingDraft {
  private steps: { clip: number; tie: boolean }[] = [];
  /** `=` was pressed: the next clip placed joins the last one's tier. */
  tieNext = false;

  constructor(readonly clips: number) {}

  /** Tiers of clip positions (0-based), best first. */
  get tiers(): number[][] {
    const out: number[][] = [];
    for (const s of this.steps) {
      if (s.tie && out.length) out[out.length - 1].push(s.clip);
      else out.push([s.clip]);
    }
    return out;
  }

  get complete(): boolean {
    return this.steps.length === this.clips;
  }

  get placed(): number {
    return this.steps.length;
  }

  /** The clip's place (1 is best; tied clips share one), or null while it has none. */
  rankOf(clip: number): number | null {
    const i = this.tiers.findIndex((t) => t.includes(clip));
    return i < 0 ? null : i + 1;
  }

  /** Whether the clip shares its place with another. */
  tied(clip: number): boolean {
    return (this.tiers.find((t) => t.includes(clip))?.length ?? 0) > 1;
  }

  /** Places the clip next (or tied with the last one after `=`); false if it already has a place. */
  place(clip: number): boolean {
    if (clip < 0 || clip >= this.clips || this.rankOf(clip) !== null) return false;
    this.steps.push({ clip, tie: this.tieNext && this.steps.length > 0 });
    this.tieNext = false;
    return true;
  }

  /** Arms a tie with the last clip placed; false when there is none to tie with. */
  tie(): boolean {
    if (this.steps.length === 0 || this.complete) return false;
    this.tieNext = true;
    return true;
  }

  /** Takes back the last step: an armed tie first, else the last clip placed. */
  back(): boolean {
    if (this.tieNext) {
      this.tieNext = false;
      return true;
    }
    return this.steps.pop() !== undefined;
  }

  response(): RankingResponse {
    return { kind: "ranking", order: this.tiers };
  }

  /** "2 > 1 = 3", in the clips' numbers as the page shows them. */
  text(): string {
    return this.tiers.map((t) => t.map((c) => c + 1).join(" = ")).join(" > ");
  }
}

export class RatingDraft {
  readonly scores: (number | null)[];
  /** The clip the number keys score. */
  selected = 0;
  private history: { clip: number; was: number | null }[] = [];

  constructor(
    readonly clips: number,
    readonly scale: number,
  ) {
    this.scores = Array.from({ length: clips }, () => null);
  }

  get complete(): boolean {
    return this.scores.every((s) => s !== null);
  }

  select(clip: number): void {
    if (clip >= 0 && clip < this.clips) this.selected = clip;
  }

  /** Moves the selection by one, round the clips. */
  move(by: 1 | -1): void {
    this.selected = (this.selected + by + this.clips) % this.clips;
  }

  /** Scores a clip (the selected one by default) and selects the next one without a score. */
  set(score: number, clip = this.selected): boolean {
    if (!Number.isInteger(score) || score < 1 || score > this.scale || clip < 0 || clip >= this.clips) return false;
    this.history.push({ clip, was: this.scores[clip] });
    this.scores[clip] = score;
    for (let step = 1; step <= this.clips; step++) {
      const c = (clip + step) % this.clips;
      if (this.scores[c] === null) {
        this.selected = c;
        return true;
      }
    }
    this.selected = clip;
    return true;
  }

  /** Takes back the last score given, and selects its clip. */
  back(): boolean {
    const last = this.history.pop();
    if (!last) return false;
    this.scores[last.clip] = last.was;
    this.selected = last.clip;
    return true;
  }

  response(): RatingResponse {
    if (!this.complete) throw new Error("a rating is sent only when every clip has a score");
    return { kind: "rating", scores: this.scores as number[] };
  }

  text(): string {
    return this.scores.map((s) => s ?? "–").join(", ");
  }
}
