/** Progress figures of a labelling session. The counts (labels in total, this round) come from
 * the server; only the teacher's pace is measured here, from this page's answers. */

export const RATE_WINDOW_MS = 5 * 60_000;
/** Below this much observed time a rate is noise (two quick answers read as hundreds a minute). */
export const RATE_MIN_SPAN_MS = 20_000;

export class LabelRate {
  private times: number[] = [];
  private since: number | null = null;

  /** The teacher started looking (the first pair was shown): the pace counts from here. */
  start(atMs: number): void {
    this.since ??= atMs;
  }

  record(atMs: number): void {
    this.start(atMs);
    this.times.push(atMs);
  }

  undo(): void {
    this.times.pop();
  }

  /** Labels per minute over the last `windowMs`, or null while too little time has passed. */
  perMinute(nowMs: number, windowMs = RATE_WINDOW_MS): number | null {
    if (this.since === null) return null;
    const from = Math.max(nowMs - windowMs, this.since);
    const span = nowMs - from;
    if (span < RATE_MIN_SPAN_MS) return null;
    const n = this.times.filter((t) => t >= from && t <= nowMs).length;
    return (n / span) * 60_000;
  }
}

export function rateText(perMinute: number | null): string {
  return perMinute === null ? "–" : perMinute.toFixed(1);
}

export function roundText(answered: number, size: number): string {
  return size > 0 ? `${Math.min(answered, size)} of ${size}` : "–";
}

export function waitingMessage(estimateSeconds: number | null | undefined, rendering: number): string {
  if (rendering > 0 && estimateSeconds != null) {
    return `Preparing the next pair: ready in about ${Math.max(1, Math.round(estimateSeconds))} s`;
  }
  if (rendering > 0) return "Preparing the next pair…";
  return "The robot is practising; it will ask for new comparisons after its next round";
}
