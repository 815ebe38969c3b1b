import { describe, expect, it } from "vitest";
import { renderChart, pathFor, extent, fmt } from "../src/logic/chart";
import { SyncClock, type Media } from "../src/logic/clock";
import { actionForKey, isAnswer } from "../src/logic/keys";
import { LabelStats, waitingMessage } from "../src/logic/stats";

class FakeMedia implements Media {
  currentTime = 0;
  paused = true;
  playbackRate = 1;
  constructor(public duration: number) {}
  play() { this.paused = false; }
  pause() { this.paused = true; }
}

describe("keys", () => {
  it("maps the documented shortcuts", () => {
    expect(actionForKey("ArrowLeft")).toBe("left");
    expect(actionForKey("ArrowRight")).toBe("right");
    expect(actionForKey("ArrowUp")).toBe("equal");
    expect(actionForKey("=")).toBe("equal");
    expect(actionForKey("ArrowDown")).toBe("skip");
    expect(actionForKey(" ")).toBe("playpause");
    expect(actionForKey("z")).toBe("undo");
    expect(actionForKey("q")).toBeNull();
    expect(actionForKey("z", true)).toBeNull(); // Ctrl+Z stays the browser's
    expect(isAnswer("skip") && !isAnswer("undo")).toBe(true);
  });
});

describe("SyncClock", () => {
  it("drives both clips from one time, holds the shorter one and loops", () => {
    let now = 0;
    const a = new FakeMedia(3.2), b = new FakeMedia(2.0);
    const c = new SyncClock([a, b], () => now);
    c.play();
    expect(a.paused || b.paused).toBe(false);
    now = 1500;
    c.sync();
    expect(c.time()).toBeCloseTo(1.5);
    expect(Math.abs(a.currentTime - 1.5)).toBeLessThan(0.1);
    now = 2500; // past b's end: b rests on its last frame, a plays on
    c.sync();
    expect(b.paused).toBe(true);
    expect(b.currentTime).toBeCloseTo(1.999, 2);
    now = 3500; // past the longer clip: loop
    expect(c.time()).toBeCloseTo(0.3);
  });

  it("pauses, seeks and changes speed without jumps", () => {
    let now = 0;
    const a = new FakeMedia(4), b = new FakeMedia(4);
    const c = new SyncClock([a, b], () => now);
    c.play();
    now = 1000;
    c.pause();
    expect(c.time()).toBeCloseTo(1);
    now = 5000;
    expect(c.time()).toBeCloseTo(1); // paused time does not advance
    c.seek(2.5);
    expect(a.currentTime).toBeCloseTo(2.5);
    c.play();
    c.setRate(2);
    expect(a.playbackRate).toBe(2);
    now = 5500;
    expect(c.time()).toBeCloseTo(3.5);
    c.loop = false;
    now = 9000;
    c.sync();
    expect(c.playing).toBe(false);
    expect(c.time()).toBeCloseTo(4);
  });
});

describe("LabelStats", () => {
  it("counts per round and per minute, and undoes", () => {
    const s = new LabelStats();
    s.record(0, 0);
    s.record(0, 30_000);
    s.record(1, 60_000);
    expect(s.inRound(0)).toBe(2);
    expect(s.inRound(1)).toBe(1);
    expect(s.perMinute(60_000)).toBeCloseTo(3);
    s.undo(1);
    expect(s.inRound(1)).toBe(0);
    expect(s.total).toBe(2);
  });

  it("explains the wait", () => {
    expect(waitingMessage(2.4, 3)).toContain("about 2 s");
    expect(waitingMessage(null, 0)).toContain("next round");
  });
});

describe("charts", () => {
  it("draws a path through the points within the frame", () => {
    const d = pathFor([[0, 0], [10, 1]], [0, 10], [0, 1], 420, 180);
    expect(d.startsWith("M44.0,156.0")).toBe(true);
    expect(d.endsWith("L410.0,26.0")).toBe(true);
    expect(extent([2, 2])).toEqual([1.5, 2.5]);
    const svg = renderChart([{ name: "success", color: "#000", points: [[0, 0.1], [5, 0.4]] }], { width: 420, height: 180, title: "Success <rate>", yMin: 0, yMax: 1 });
    expect(svg).toContain("<path");
    expect(svg).toContain("Success &lt;rate&gt;");
    expect(renderChart([], { width: 100, height: 50, title: "x" })).toContain("no data yet");
    expect(fmt(12500)).toBe("12.5k");
  });
});
