/** One clock for a query's clips: all play, pause, seek, loop and change speed together. */

export interface Media {
  currentTime: number;
  readonly duration: number;
  readonly paused: boolean;
  playbackRate: number;
  play(): Promise<void> | void;
  pause(): void;
}

export const SPEEDS = [0.5, 0.75, 1, 1.5, 2] as const;
const MAX_DRIFT = 0.08; // seconds a clip may drift from the clock before it is corrected

export class SyncClock {
  private origin = 0; // clock time at `since`
  private since = 0; // wall time (ms) when the clock last started or was set
  private running = false;
  rate = 1;
  loop = true;

  constructor(
    private media: Media[],
    private now: () => number = () => performance.now(),
  ) {}

  /** Puts other clips on the clock (a query of another size), at its time and speed. */
  setMedia(media: Media[]): void {
    for (const m of this.media) m.pause();
    this.media = media;
    for (const m of media) m.playbackRate = this.rate;
    this.sync(true);
  }

  /** The longer clip's length: the shorter one holds its last frame. */
  get duration(): number {
    const ds = this.media.map((m) => m.duration).filter((d) => Number.isFinite(d) && d > 0);
    return ds.length ? Math.max(...ds) : 0;
  }

  get playing(): boolean {
    return this.running;
  }

  time(): number {
    if (!this.running) return this.origin;
    const t = this.origin + ((this.now() - this.since) / 1000) * this.rate;
    const d = this.duration;
    if (d > 0 && t >= d) return this.loop ? t % d : d;
    return t;
  }

  play(): void {
    if (this.running) return;
    if (this.duration > 0 && this.origin >= this.duration) this.origin = 0;
    this.since = this.now();
    this.running = true;
    for (const m of this.media) void m.play();
    this.sync(true);
  }

  pause(): void {
    this.origin = this.time();
    this.running = false;
    for (const m of this.media) m.pause();
    this.sync(true);
  }

  toggle(): void {
    if (this.running) this.pause();
    else this.play();
  }

  seek(t: number): void {
    this.origin = Math.max(0, Math.min(t, this.duration || t));
    this.since = this.now();
    this.sync(true);
  }

  setRate(rate: number): void {
    this.origin = this.time();
    this.since = this.now();
    this.rate = rate;
    for (const m of this.media) m.playbackRate = rate;
  }

  /** Called every animation frame: keeps each clip on the clock. */
  sync(force = false): void {
    const t = this.time();
    if (this.running && !this.loop && this.duration > 0 && t >= this.duration) {
      this.origin = this.duration;
      this.running = false;
    }
    for (const m of this.media) {
      const target = Math.min(t, Math.max(0, (m.duration || 0) - 0.001));
      const ended = target < t; // the shorter clip rests on its last frame
      if (force || Math.abs(m.currentTime - target) > MAX_DRIFT) m.currentTime = target;
      if (this.running && !ended && m.paused) void m.play();
      if ((!this.running || ended) && !m.paused) m.pause();
    }
  }
}
