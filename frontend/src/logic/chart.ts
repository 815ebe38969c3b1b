/** The dashboard's charts as data: which metrics each one draws, and the metrics' points
 * aligned on one x axis (learning steps), as uPlot takes them. Drawing is uPlot's. */

export interface Line {
  metric: string;
  label: string;
  color: string;
}

export interface ChartSpec {
  title: string;
  /** The y axis: what is measured, with its unit. */
  yLabel: string;
  lines: Line[];
  yRange?: [number, number];
  /** Drawn instead while the chart's own metrics have no data (a task without an expert return). */
  fallback?: { spec: Pick<ChartSpec, "yLabel" | "lines"> };
}

export const CHARTS: ChartSpec[] = [
  { title: "Evaluation success rate", yLabel: "success rate (0-1)", yRange: [0, 1],
    lines: [{ metric: "eval/success", label: "success", color: "#1f6fd1" },
      // The best evaluation so far: the policy "Download best policy" gives.
      { metric: "eval/best_success", label: "best kept", color: "#ff7f0e" }] },
  { title: "Normalised return", yLabel: "return / expert's", lines: [{ metric: "eval/normalized_return", label: "normalised return", color: "#2ca02c" }],
    fallback: { spec: { yLabel: "return", lines: [{ metric: "eval/return", label: "return (no expert to normalise by)", color: "#5a6375" }] } } },
  { title: "Feedback", yLabel: "count", lines: [
    { metric: "feedback/labels_given", label: "labels given", color: "#d62728" },
    { metric: "feedback/labels", label: "held by the learner", color: "#e7969c" },
    { metric: "feedback/in_window", label: "in window", color: "#ff7f0e" },
    { metric: "feedback/demonstrations", label: "demonstrations", color: "#9467bd" }] },
  { title: "LDRE losses", yLabel: "loss", lines: [
    { metric: "train/ldre_demo_loss", label: "demonstration BCE", color: "#8c564b" },
    { metric: "train/ldre_pref_loss", label: "preference hinge", color: "#e377c2" }] },
  { title: "Training speed", yLabel: "env steps/s", lines: [{ metric: "train/steps_per_second", label: "steps/s", color: "#17becf" }] },
];

export type Points = Array<{ step: number; value: number }>;

/** [xs, ys per line]: the union of the lines' steps, sorted, and each line's value at each
 * step (null where it has none, so uPlot leaves a gap rather than inventing a value). */
export function align(lines: Points[]): [number[], ...Array<Array<number | null>>] {
  const xs = [...new Set(lines.flatMap((l) => l.map((p) => p.step)))].sort((a, b) => a - b);
  const at = new Map(xs.map((x, i) => [x, i]));
  const ys = lines.map((l) => {
    const y: Array<number | null> = new Array(xs.length).fill(null);
    for (const p of l) y[at.get(p.step) as number] = Number.isFinite(p.value) ? p.value : null;
    return y;
  });
  return [xs, ...ys];
}

/** Points are drawn where lines alone would not show the data: a single point, or a few. */
export function showPoints(n: number): boolean {
  return n <= 40;
}

export function fmt(v: number | null | undefined): string {
  if (v == null || !Number.isFinite(v)) return "–";
  const a = Math.abs(v);
  if (a >= 1e6) return `${(v / 1e6).toFixed(1)}M`;
  if (a >= 1e3) return `${(v / 1e3).toFixed(1)}k`;
  if (a >= 10 || v === 0) return v.toFixed(0);
  return v.toFixed(2);
}

/** The best evaluation so far, from the learner's eval/new_best marks: "success 100 % at 12,000
 * steps", or null before any. */
export function bestText(series: Record<string, Points>): string | null {
  const marks = (series["eval/new_best"] ?? []).filter((p) => p.value === 1);
  const last = marks[marks.length - 1];
  if (!last) return null;
  const success = (series["eval/success"] ?? []).find((p) => p.step === last.step);
  const rate = success ? `success ${Math.round(success.value * 100)} %` : "the best evaluation";
  return `${rate} at ${last.step.toLocaleString("en")} learning steps`;
}
