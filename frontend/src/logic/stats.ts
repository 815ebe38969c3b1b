/** Progress figures of a labelling session. */

export class LabelStats {
  private times: number[] = [];
  private perRound = new Map<number, number>();

  record(round: number, atMs: number): void {
    this.times.push(atMs);
    this.perRound.set(round, (this.perRound.get(round) ?? 0) + 1);
  }

  undo(round: number): void {
    this.times.pop();
    const n = this.perRound.get(round) ?? 0;
    if (n > 0) this.perRound.set(round, n - 1);
  }

  get total(): number {
    return this.times.length;
  }

  inRound(round: number): number {
    return this.perRound.get(round) ?? 0;
  }

  /** Labels per minute over the last `windowMs` (default 5 minutes). */
  perMinute(nowMs: number, windowMs = 5 * 60_000): number {
    const recent = this.times.filter((t) => nowMs - t <= windowMs);
    if (recent.length < 2) return recent.length;
    const span = Math.max(nowMs - recent[0], 1);
    return (recent.length / span) * 60_000;
  }
}

export function waitingMessage(estimateSeconds: number | null | undefined, rendering: number): string {
  if (rendering > 0 && estimateSeconds != null) {
    return `Preparing the next pair: ready in about ${Math.max(1, Math.round(estimateSeconds))} s`;
  }
  if (rendering > 0) return "Preparing the next pair…";
  return "The robot is practising; it will ask for new comparisons after its next round";
}
