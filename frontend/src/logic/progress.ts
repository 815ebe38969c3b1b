/** A run's wait in words: its phase, steps done of planned, and the time left (from the server's
 * estimate at the worker's recent speed). */

export interface PhaseFigures {
  phase_label: string;
  phase_done: number;
  phase_planned: number;
  seconds_left?: number | null;
  /** The run's status: a running run with no time left yet is still measuring its speed. */
  status?: string;
}

/** The time left, or "estimating" while a running run's speed is being measured. */
function timeLeft(r: PhaseFigures, sep: string): string {
  if (r.seconds_left != null) return `${sep}${duration(r.seconds_left)} left`;
  return r.status === "running" ? `${sep}estimating the time left` : "";
}

export function duration(seconds: number): string {
  if (seconds < 60) return `about ${Math.max(5, Math.round(seconds / 5) * 5)} s`;
  const minutes = Math.round(seconds / 60);
  if (minutes < 60) return `about ${minutes} min`;
  const h = Math.floor(minutes / 60);
  const m = minutes % 60;
  return `about ${h} h${m ? ` ${m} min` : ""}`;
}

const n = (x: number) => x.toLocaleString("en-US");

export function phaseText(r: PhaseFigures): string {
  const left = timeLeft(r, " · ");
  return `${r.phase_label} ${n(r.phase_done)} / ${n(r.phase_planned)} steps${left}`;
}

export function phaseFraction(r: PhaseFigures): number {
  return r.phase_planned > 0 ? Math.min(1, r.phase_done / r.phase_planned) : 0;
}

/** The label page's wait while the run pre-trains: why there is nothing to judge, and how long. */
export function pretrainingWait(r: PhaseFigures): string | null {
  if (r.phase_label !== "pre-training") return null;
  const left = timeLeft(r, ", ");
  return `The robot explores on its own before it asks you anything: ${n(r.phase_done)} of ${n(r.phase_planned)} steps${left}.`;
}
