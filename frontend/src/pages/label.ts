import { api, errorText, getToken, type LabelProgress, type NextQuery, type QueryOut, type Run, type TeacherResponse } from "../api";
import { SPEEDS, SyncClock } from "../logic/clock";
import { RankingDraft, RatingDraft } from "../logic/drafts";
import { ANSWER_LABEL, focusOf, isAnswer, isDigit, keyDecision, PAIR, shortcutsFor, type Action, type Answer,
  type Digit, type Mode } from "../logic/keys";
import { ClipStage } from "./clips";
import { ExplanationStrips } from "./strips";
import { LabelRate, rateText, roundText, waitingMessage } from "../logic/stats";
import { phaseText, pretrainingWait } from "../logic/progress";
import { h, mount } from "../dom";

/** What each of the pair's four answers says, in the API's (and the learner's) vocabulary;
 * "skip" (can't tell) answers a query of any kind. */
const RESPONSE: Readonly<Record<Answer, TeacherResponse>> = {
  left: { kind: "preference", choice: "first" },
  right: { kind: "preference", choice: "second" },
  equal: { kind: "preference", choice: "equal" },
  skip: { kind: "cant_tell" },
};

declare global {
  interface Window {
    /** Read by the browser test: answers sent and the time from an answer to the next playable pair. */
    __ailp?: { answered: number; readyTimes: number[]; shown: number | null; busy?: boolean };
  }
}

/** What a query asks, as the keys and the stage read it. */
function modeOf(q: QueryOut): Mode {
  if (q.kind === "ranking") return { kind: "ranking", clips: q.clips.length };
  if (q.kind === "rating") return { kind: "rating", clips: q.clips.length, scale: q.rating_scale.length };
  return PAIR;
}

const QUESTION: Readonly<Record<Mode["kind"], string>> = {
  preference: "which attempt is better?",
  ranking: "order the attempts, best first",
  rating: "score each attempt",
};

function whenPlayable(v: HTMLVideoElement): Promise<void> {
  if (v.readyState >= HTMLMediaElement.HAVE_FUTURE_DATA) return Promise.resolve();
  return new Promise((resolve) => v.addEventListener("canplay", () => resolve(), { once: true }));
}

export function labelPage(root: HTMLElement, runId: number | null): () => void {
  const probe: NonNullable<Window["__ailp"]> = { answered: 0, readyTimes: [], shown: null };
  window.__ailp = probe;
  const rate = new LabelRate();
  let current: QueryOut | null = null; // the query being loaded or shown
  let visible: QueryOut | null = null; // the query whose clips are playing: the only one answers go to
  let mode: Mode = PAIR;
  let draft: RankingDraft | RatingDraft | null = null; // a ranking or a rating not yet complete
  let next: QueryOut | null = null;
  let busy = false;
  let undoWanted = false;
  let answeredAt: number | null = null;
  let shownAt = 0;
  let poll: number | undefined;
  let alive = true;
  let advancing: Promise<void> | null = null;
  const done = new Set<number>(); // answered here: never shown again, whatever arrives late

  const status = h("p", { class: "muted", id: "label-status" });
  const savedText = h("span", { id: "saved-text" });
  const savedUndo = h("button", { class: "small", id: "saved-undo", onclick: () => void act("undo") }, "Undo");
  const saved = h("div", { class: "saved", id: "saved", role: "status", "aria-live": "polite", hidden: true },
    savedText, savedUndo);
  let savedTimer: number | undefined;
  const confirmSaved = (text: string) => {
    savedText.textContent = text;
    saved.hidden = false;
    window.clearTimeout(savedTimer);
    savedTimer = window.setTimeout(() => (saved.hidden = true), 4000);
  };
  const error = h("p", { class: "error", id: "label-error" });
  const waiting = h("div", { class: "waiting", id: "waiting", hidden: true });
  const progress = {
    round: h("strong", { id: "stat-round" }, "–"),
    queue: h("strong", { id: "stat-queue" }, "0"),
    rate: h("strong", { id: "stat-rate" }, "–"),
    total: h("strong", { id: "stat-total" }, "–"),
  };
  const heading = h("h1", { id: "label-title" }, runId == null ? "Which attempt is better?" : `Run #${runId}: which attempt is better?`);
  const question = () => QUESTION[mode.kind];
  const subject = h("p", { class: "muted", id: "label-task" });
  const goal = h("p", { class: "goal", id: "label-goal" });
  const phase = h("p", { class: "muted", id: "label-phase" });
  const scrub = h("input", { type: "range", id: "scrub", min: 0, max: 1, step: 0.01, value: 0,
    "aria-label": "Position in both clips" });
  scrub.addEventListener("input", () => clock.seek(Number(scrub.value)));
  const playBtn = h("button", { id: "play", class: "small", onclick: () => clock.toggle() }, "Pause");
  // Speeds as buttons, not a <select>: an open list would swallow the answer keys until Escape.
  const speedButtons = SPEEDS.map((v) => h("button", { class: "small speed", id: `speed-${v}`, "data-speed": v,
    "aria-pressed": String(v === 1), onclick: () => setSpeed(v) }, `${v}×`));
  const speed = h("span", { class: "speeds", id: "speed", role: "group", "aria-label": "Playback speed",
    "data-value": "1" }, ...speedButtons);
  const setSpeed = (v: number) => {
    clock.setRate(v);
    speed.dataset.value = String(v);
    for (const b of speedButtons) b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === v));
  };
  const loop = h("input", { type: "checkbox", id: "loop", checked: true });
  loop.addEventListener("change", () => (clock.loop = loop.checked));
  // A control used with the mouse gives focus back, so that Space plays and pauses again; one
  // reached with the keyboard keeps it (a keyboard user's place on the page).
  for (const el of [scrub, loop, playBtn, ...speedButtons]) {
    el.addEventListener("pointerup", () => window.setTimeout(() => el.blur(), 0));
  }

  // An answer button never takes focus (a click does not move it there, Tab skips it): its key,
  // written on it, is its keyboard path, and Enter never answers.
  const keyOf: Partial<Record<Action, string>> = { left: "ArrowLeft", right: "ArrowRight", equal: "ArrowUp",
    skip: "ArrowDown", back: "Backspace" };
  const button = (id: string, text: string, action: Action) =>
    h("button", { id, class: "answer", tabindex: -1, "aria-keyshortcuts": keyOf[action],
      onmousedown: (e: Event) => e.preventDefault(), onclick: () => void act(action) }, text);
  const stage = new ClipStage(waiting, {
    // A click is the same step as its key: a clip's number, or the clicked clip's score.
    pick: (clip) => void act(String(clip + 1) as Digit),
    score: (clip, score) => {
      if (draft instanceof RatingDraft && !busy) draft.select(clip);
      void act(String(score) as Digit);
    },
    select: (clip) => {
      if (draft instanceof RatingDraft) draft.select(clip);
      stage.render(draft, scale());
    },
  });
  const scale = () => current?.rating_scale ?? [];
  stage.layout(PAIR, 2, []);
  const clock = new SyncClock(stage.videos);
  const strips = new ExplanationStrips();
  // The answers under the clips, and the shortcut list, for the kind of query on screen.
  const draftText = h("p", { class: "draft", id: "draft-text", "aria-live": "polite" });
  const answers = h("div", { class: "answers", id: "answers" });
  const shortcutList = h("ul", {});
  const undoButton = h("button", { id: "undo", class: "small", onclick: () => void act("undo") }, "Undo (Z)");
  const showMode = (m: Mode) => {
    mode = m;
    if (m.kind === "preference") {
      answers.replaceChildren(
        button("ans-left", "← Left better", "left"),
        button("ans-equal", "↑ Equal", "equal"),
        button("ans-skip", "↓ Can't tell", "skip"),
        button("ans-right", "Right better →", "right"),
        undoButton);
    } else {
      answers.replaceChildren(
        button("ans-back", "⌫ Take back", "back"),
        button("ans-skip", "↓ Can't tell", "skip"),
        undoButton);
    }
    shortcutList.replaceChildren(...shortcutsFor(m).map((s) => h("li", {}, h("kbd", {}, s.keys), ` ${s.label}`)),
      h("li", {}, h("kbd", {}, "Tab"), " then ", h("kbd", {}, "Enter"), " or ", h("kbd", {}, "Space"),
        " Use the focused button or link"));
  };
  const showDraft = () => {
    stage.render(draft, scale());
    if (draft instanceof RankingDraft) {
      const next = draft.placed === 0 ? "Press the best clip's number" : draft.tieNext ? "Tied with the last: its number"
        : "Next best";
      draftText.textContent = draft.placed ? `Ranking ${draft.text()}${draft.tieNext ? " =" : ""} · ${next}` : `${next} (1–${draft.clips}); = ties`;
    } else if (draft instanceof RatingDraft) {
      draftText.textContent = `Scores ${draft.text()} · clip ${draft.selected + 1} selected: 1 ${scale()[0] ?? ""} … ${scale().length} ${scale()[scale().length - 1] ?? ""}`;
    } else draftText.textContent = "";
  };

  const page = h("section", { class: "card label-page" },
      h("div", { class: "label-head" },
        h("div", {}, heading, goal, subject, phase),
        h("div", { class: "stats" },
          h("div", { class: "stat", title: "Queries of the learner's latest round answered, by every teacher" },
            h("span", {}, "Run's round, all teachers"), progress.round),
          h("div", { class: "stat", title: "Queries (pairs, rankings or ratings) waiting for a teacher" }, h("span", {}, "Ready to judge"), progress.queue),
          h("div", { class: "stat" }, h("span", {}, "Your pace / min"), progress.rate),
          h("div", { class: "stat" }, h("span", {}, runId == null ? "Your labels, all runs" : "Your labels"),
            progress.total))),
      stage.el,
      h("div", { class: "controls" }, playBtn, scrub, h("span", { class: "speed-label", id: "speed-label" }, "Speed ", speed), h("label", {}, loop, " Loop")),
      draftText, answers,
      saved, status, error,
      h("details", { class: "shortcuts", open: true }, h("summary", {}, "Keyboard shortcuts"), shortcutList));
  showMode(PAIR);
  mount(root, page, h("div", { class: "preload", "aria-hidden": "true" }, ...stage.preload));
  /** This page is the one on screen: a page that was left never answers or handles a key. */
  const onScreen = () => alive && page.isConnected;

  const showProgress = (p: LabelProgress) => {
    // On #/label a count over all runs has no single round: keep the playing pair's.
    if (p.round != null || runId != null) progress.round.textContent = roundText(p.round_answered, p.round_size);
    progress.total.textContent = String(p.labels);
  };
  const updateStats = (queueReady?: number) => {
    progress.rate.textContent = rateText(rate.perMinute(performance.now()));
    if (queueReady !== undefined) progress.queue.textContent = String(queueReady);
  };
  const refreshProgress = async () => {
    const { data } = await api.GET("/api/queries/progress", {
      params: { query: { run_id: runId ?? undefined } },
    });
    if (data && alive) showProgress(data);
  };

  // The run in view (the one asked for, the playing pair's, or the teacher's only run): its name,
  // task and instructions in the heading, its phase beside them, and why there is nothing to judge.
  let subjectId: number | null = runId;
  let subjectRun: Run | null = null;
  let subjectAt = -Infinity;
  let lastQueue: NextQuery["queue"] | null = null;
  const showSubject = (r: Run | null) => {
    subjectRun = r;
    if (!r) {
      heading.textContent = `Which attempt is better?`;
      subject.textContent = goal.textContent = phase.textContent = "";
      return;
    }
    heading.textContent = `${r.name || `Run #${r.id}`}: ${question()}`;
    subject.textContent = `Run #${r.id} · task ${r.task}`;
    goal.textContent = r.instructions;
    phase.textContent = r.status === "running" || r.status === "queued" ? phaseText(r) : `Run ${r.status}`;
  };
  const loadSubject = async (id: number | null, force = false) => {
    if (id === null) {
      subjectId = null;
      showSubject(null);
      return;
    }
    if (!force && id === subjectId && performance.now() - subjectAt < 5000) return;
    subjectId = id;
    subjectAt = performance.now();
    const { data } = await api.GET("/api/runs/{run_id}", { params: { path: { run_id: id } } });
    if (!onScreen() || subjectId !== id) return;
    showSubject(data ?? null);
    if (current === null && lastQueue) waiting.textContent = waitText(lastQueue);
  };
  const waitText = (queue: NextQuery["queue"]) => {
    const r = subjectRun;
    if (r) return waitingMessage(queue, { id: r.id, status: r.status, pretraining: pretrainingWait(r) });
    return waitingMessage(queue, runId == null ? null : { id: runId, status: "unknown", pretraining: null });
  };
  // Every 5 s: the pace, and the run in view (its phase and time left move while pairs play).
  const rateTimer = window.setInterval(() => {
    if (!onScreen()) return;
    updateStats();
    if (subjectId !== null) void loadSubject(subjectId);
  }, 5000);

  // A run this teacher cannot see (or that does not exist): say so once, and stop asking.
  const refuse = (message: string) => {
    alive = false;
    window.clearTimeout(poll);
    window.clearInterval(rateTimer);
    mount(root, h("section", { class: "card", id: "label-refused" }, h("h1", {}, "Nothing to label here"),
      h("p", {}, message), h("p", {}, h("a", { href: "#/runs" }, "Back to the runs"))));
  };

  const setWaiting = (nq: NextQuery | null) => {
    const isWaiting = current === null;
    waiting.hidden = !isWaiting;
    stage.el.classList.toggle("is-waiting", isWaiting);
    for (const b of root.querySelectorAll<HTMLButtonElement>("button.answer")) b.disabled = isWaiting;
    stage.setDisabled(isWaiting);
    scrub.disabled = isWaiting;
    if (isWaiting && nq) {
      lastQueue = nq.queue;
      waiting.textContent = waitText(nq.queue);
      void loadSubject(nq.run_id ?? null);
    }
  };

  const show = async (q: QueryOut) => {
    window.clearTimeout(poll);
    current = q;
    visible = null;
    setWaiting(null);
    clock.pause();
    if (runId == null) void loadSubject(q.run_id);
    const m = modeOf(q);
    if (stage.layout(m, q.clips.length, q.rating_scale)) clock.setMedia(stage.videos);
    if (JSON.stringify(m) !== JSON.stringify(mode)) showMode(m);
    if (subjectRun) showSubject(subjectRun);
    draft = m.kind === "ranking" ? new RankingDraft(m.clips) : m.kind === "rating" ? new RatingDraft(m.clips, m.scale) : null;
    showDraft();
    stage.videos.forEach((v, i) => (v.src = q.clips[i].url));
    strips.show(stage.boxes, q.explanation);
    status.textContent = `${m.kind === "preference" ? "Pair" : `Query of ${q.clips.length} clips`} ${q.id} (round ${q.round})`;
    await Promise.all(stage.videos.map(whenPlayable));
    if (current !== q || !onScreen()) return;
    clock.seek(0);
    clock.play();
    visible = q;
    shownAt = performance.now();
    rate.start(shownAt);
    probe.shown = q.id;
    if (answeredAt !== null) {
      probe.readyTimes.push(shownAt - answeredAt);
      answeredAt = null;
    }
    updateStats();
  };

  const fetchNext = async (exclude: number[]): Promise<NextQuery | null> => {
    const { data, error: err, response } = await api.GET("/api/queries/next", {
      params: { query: { run_id: runId ?? undefined, exclude: exclude.length ? exclude : undefined } },
    });
    if (response.status === 404 || response.status === 403) {
      refuse(runId == null ? errorText(err) : `Run #${runId} does not exist, or you have not been invited to it.`);
      return null;
    }
    if (data) {
      updateStats(data.queue.ready);
      showProgress(data.progress);
    }
    return data ?? null;
  };

  const prefetch = async () => {
    if (!current || next) return;
    const nq = await fetchNext([current.id]);
    if (nq?.query && nq.query.id !== current?.id && !done.has(nq.query.id) && !next) {
      next = nq.query;
      next.clips.slice(0, stage.preload.length).forEach((c, i) => (stage.preload[i].src = c.url));
    }
  };

  // One advance at a time: a poll and an answer must not both pick the next pair.
  const advance = (): Promise<void> => {
    advancing ??= advanceOnce().finally(() => (advancing = null));
    return advancing;
  };

  const advanceOnce = async () => {
    window.clearTimeout(poll);
    if (next && done.has(next.id)) next = null;
    if (next) {
      const q = next;
      next = null;
      await show(q);
      void prefetch();
      return;
    }
    current = null;
    const nq = await fetchNext([...done].slice(-20));
    if (nq?.query && !done.has(nq.query.id)) {
      await show(nq.query);
      void prefetch();
    } else if (onScreen()) {
      setWaiting(nq);
      poll = window.setTimeout(() => void advance(), 1000);
    }
  };

  const act = async (action: Action) => {
    if (!onScreen()) return;
    if (action === "playpause") return clock.toggle();
    if (busy) {
      // An answer while one is being sent is dropped (it would answer a pair not yet seen);
      // an undo is kept and done next: it is what a teacher presses right after a slip.
      if (action === "undo") undoWanted = true;
      return;
    }
    busy = probe.busy = true;
    error.textContent = "";
    try {
      if (action === "undo") {
        const { data, error: err } = await api.POST("/api/queries/undo", { body: { run_id: runId ?? undefined } });
        if (!data) {
          error.textContent = errorText(err);
          return;
        }
        if (current && current.id !== data.id) next = current;
        done.delete(data.id);
        rate.undo();
        saved.hidden = true;
        void refreshProgress();
        await show(data);
        status.textContent = `Undone: pair ${data.id} is back`;
        return;
      }
      // Only the query that is visibly playing can be answered: not one still loading, not one
      // from a page that was left.
      if (!visible || visible !== current) return;
      if (isAnswer(action)) {
        if (mode.kind !== "preference" && action !== "skip") return;
        await send(visible, RESPONSE[action], ANSWER_LABEL[action]);
        return;
      }
      if (!editDraft(action)) return;
      showDraft();
      if (draft?.complete) {
        const text = draft instanceof RankingDraft ? `ranking ${draft.text()}` : `scores ${draft.text()}`;
        await send(visible, draft.response(), text);
      }
    } finally {
      busy = probe.busy = false;
      updateStats();
      if (undoWanted) {
        undoWanted = false;
        void act("undo");
      }
    }
  };

  /** One step of a ranking or a rating; whether it changed the draft. */
  const editDraft = (action: Action): boolean => {
    if (draft instanceof RankingDraft) {
      if (isDigit(action)) return draft.place(Number(action) - 1);
      if (action === "tie") return draft.tie();
      if (action === "back") return draft.back();
    } else if (draft instanceof RatingDraft) {
      const changed = isDigit(action) ? draft.set(Number(action))
        : action === "back" ? draft.back()
        : action === "prev" || action === "next" ? (draft.move(action === "next" ? 1 : -1), true) : false;
      if (changed) stage.follow(draft);
      return changed;
    }
    return false;
  };
  const send = async (q: QueryOut, response: TeacherResponse, text: string) => {
    answeredAt = performance.now();
    const { data, error: err } = await api.POST("/api/queries/{query_id}/answer", {
      params: { path: { query_id: q.id } },
      body: { response, time_taken_ms: Math.round(performance.now() - shownAt) },
    });
    if (!data) {
      error.textContent = `Not saved: ${errorText(err)}`;
      answeredAt = null;
      if (/do not hold/.test(error.textContent)) await advance();
      else if (draft) {
        draft.back(); // the last step is taken back, so the teacher can send it again
        showDraft();
      }
      return;
    }
    probe.answered += 1;
    done.add(q.id);
    rate.record(performance.now());
    confirmSaved(`Saved: ${text}`);
    await advance(); // its /next (the query's, or the prefetch's) brings the server's counts
  };

  // In the capture phase, before the focused control sees the key.
  const modified = (e: KeyboardEvent) => e.ctrlKey || e.metaKey || e.altKey;
  const onKey = (e: KeyboardEvent) => {
    if (!onScreen()) return;
    const d = keyDecision(e.key, modified(e), focusOf(document.activeElement), mode);
    if (d.block) {
      e.preventDefault();
      e.stopPropagation();
    }
    if (d.action && !e.repeat) void act(d.action);
  };
  // A button or a checkbox acts on Space's key-up: that half is the page's too.
  const onKeyUp = (e: KeyboardEvent) => {
    if (!onScreen()) return;
    if (keyDecision(e.key, modified(e), focusOf(document.activeElement), mode).block) e.preventDefault();
  };
  document.addEventListener("keydown", onKey, { capture: true });
  document.addEventListener("keyup", onKeyUp, { capture: true });

  let raf = 0;
  const frame = () => {
    clock.sync();
    const d = clock.duration;
    if (d > 0) {
      scrub.max = String(d);
      scrub.value = String(clock.time());
      strips.draw(clock.time() / d);
    }
    playBtn.textContent = clock.playing ? "Pause" : "Play";
    raf = requestAnimationFrame(frame);
  };
  raf = requestAnimationFrame(frame);
  void advance();
  if (runId != null) void loadSubject(runId, true);

  // The pairs this page holds go back to the queue when it is left (or the tab is closed), so
  // that they wait for nobody; keepalive lets the request outlive a closing page.
  const releaseHeld = () => {
    const ids = [...new Set([current?.id, visible?.id, next?.id].filter((x): x is number => x != null))];
    if (!ids.length) return;
    current = visible = next = null;
    void fetch("/api/queries/release", {
      method: "POST",
      keepalive: true,
      headers: { Authorization: `Bearer ${getToken() ?? ""}`, "Content-Type": "application/json" },
      body: JSON.stringify({ query_ids: ids }),
    }).catch(() => undefined);
  };
  window.addEventListener("pagehide", releaseHeld);

  return () => {
    alive = false;
    releaseHeld();
    window.removeEventListener("pagehide", releaseHeld);
    window.clearInterval(rateTimer);
    window.clearTimeout(savedTimer);
    document.removeEventListener("keydown", onKey, { capture: true });
    document.removeEventListener("keyup", onKeyUp, { capture: true });
    cancelAnimationFrame(raf);
    window.clearTimeout(poll);
    clock.pause();
  };
}
