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

/** What the queue says about the pairs in scope (the API's QueueState). */
export interface QueueFigures {
  rendering: number;
  rendering_now: number;
  estimate_seconds?: number | null;
}

/** The run the label page is about, as far as its wait goes. */
export interface RunWait {
  id: number;
  status: string;
  /** Why there is nothing to judge while it pre-trains, and how long (logic/progress). */
  pretraining: string | null;
}

const HALTED = ["pausing", "paused", "stopping"];
const ENDED = ["completed", "stopped", "failed"];

/** Why there is no pair to judge, in the words of the real state: a clip being made, a run an
 * admin halted or that ended, clips nobody is making, pre-training, or the learner's practice. */
export function waitingMessage(queue: QueueFigures, run: RunWait | null): string {
  if (queue.rendering_now > 0) {
    const est = queue.estimate_seconds;
    return est != null ? `Preparing the next pair: ready in about ${Math.max(1, Math.round(est))} s` : "Preparing the next pair…";
  }
  if (run && HALTED.includes(run.status)) return `Run #${run.id} is ${run.status}: its pairs come back when an admin resumes it.`;
  if (run && ENDED.includes(run.status)) return `Run #${run.id} has ${run.status === "failed" ? "failed" : "ended"}: it asks nothing more.`;
  if (queue.rendering > 0) {
    const n = queue.rendering;
    return `${n} ${n === 1 ? "pair waits" : "pairs wait"} for clips that no worker is making right now; they appear once a training worker runs.`;
  }
  if (run?.pretraining) return run.pretraining;
  if (run === null) return "Nothing to judge in your runs right now: new pairs come after a robot's next round of practice.";
  return "The robot is practising; it will ask for new comparisons after its next round";
}
