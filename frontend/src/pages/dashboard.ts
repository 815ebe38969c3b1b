import { api, errorText, getToken, streamEvents, type Demonstration, type Gold, type Invited, type Run, type TeacherFit } from "../api";
import { bestText, CHARTS, type Points } from "../logic/chart";
import { LiveChart } from "./charts";
import { phaseText } from "../logic/progress";
import { fitText, goldText, holdText } from "../logic/teachers";
import { h, mount, saveFile } from "../dom";

/** The learner's count (what its feedback/demonstrations metric says): those it started with
 * and the uploads it took; rejected uploads are named apart. */
function demoCount(fb: Run["feedback"]): string {
  const start = fb?.demonstrations_at_start ?? 0;
  const uploaded = fb?.demonstrations ?? 0;
  const parts = [`${start} at start`, `${uploaded} uploaded`];
  if (fb?.demonstrations_rejected) parts.push(`${fb.demonstrations_rejected} rejected`);
  return `${start + uploaded} (${parts.join(", ")})`;
}

function summary(run: Run): HTMLElement {
  const fb = run.feedback;
  const labels = Object.values(fb?.labels ?? {}).reduce((a, b) => a + b, 0);
  const cell = (k: string, v: string, id: string) => h("div", { class: "stat" }, h("span", {}, k), h("strong", { id }, v));
  return h("div", { class: "stats" },
    cell("Status", run.status, "dash-status"),
    cell("Phase", run.phase, "dash-phase"),
    cell("Progress", run.status === "completed" ? "done" : phaseText(run), "dash-progress"),
    cell("Learning steps", `${run.learning_steps} / ${run.steps}`, "dash-steps"),
    cell("Speed", `${run.steps_per_second.toFixed(0)} steps/s`, "dash-speed"),
    cell("Labels", String(labels), "dash-labels"),
    cell("Used by the learner", String(fb?.labels_used ?? 0), "dash-used"),
    cell("Queries ready", String(fb?.queries_ready ?? 0), "dash-ready"),
    cell("Last success", run.last_success == null ? "–" : `${Math.round(run.last_success * 100)}%`, "dash-success"),
    cell("Demonstrations", demoCount(fb), "dash-demos"),
  );
}

/** "Record a demonstration": the service starts a tele-operation viewer for this run and the
 * UI opens it; where the service starts none, the ``ailp teleop`` command to run instead. */
function teleopBox(runId: number, list: HTMLElement): { box: HTMLElement; show: (refused: string | null) => void } {
  const note = h("p", { class: "muted", id: "teleop-note" },
    "Drive the robot yourself: the demonstration you record is uploaded to this run.");
  const button = h("button", { id: "teleop-start", type: "button", onclick: () => void start() }, "Record a demonstration");
  const offer = h("p", {}, button);
  const refusedNote = h("p", { class: "muted", id: "teleop-refused", hidden: true });
  // A method that would never read a recording is offered none (the API refuses it too).
  const show = (refused: string | null) => {
    offer.hidden = note.hidden = refused !== null;
    refusedNote.hidden = refused === null;
    refusedNote.textContent = refused ? `No recording here: ${refused}.` : "";
  };
  const start = async () => {
    // Opened now, while the click still counts as the user's: after the wait a browser would
    // block a new window as a pop-up.
    const viewer = window.open("about:blank", "_blank");
    note.textContent = "Starting the viewer…";
    const { data, error } = await api.POST("/api/runs/{run_id}/teleop", { params: { path: { run_id: runId } } });
    if (!data) {
      viewer?.close();
      note.textContent = `Could not start a viewer: ${errorText(error)}`;
      return;
    }
    if (data.url) {
      if (viewer) viewer.location.href = data.url;
      const minutes = Math.round((data.idle_timeout_seconds ?? 0) / 60);
      note.replaceChildren("Viewer open at ", h("a", { href: data.url, target: "_blank", rel: "noopener" }, data.url),
        ` (it stops after ${minutes} min without a browser). Or run it on your own machine: `, h("code", {}, data.command));
    } else {
      viewer?.close();
      note.replaceChildren("Run this on your machine (the token works for this run only): ", h("code", {}, data.command));
    }
  };
  return { box: h("section", { class: "card" }, h("h2", {}, "Demonstrations"), offer, note, refusedNote, list), show };
}

/** The run's uploaded demonstrations: whether each succeeded, and whether the learner has it. */
function demoTable(demos: Demonstration[]): HTMLElement {
  if (demos.length === 0) return h("p", { class: "muted", id: "demo-list" }, "No demonstrations uploaded yet.");
  const state = (d: Demonstration) => (d.rejected ? "rejected" : d.used ? "taken by the learner" : "waiting for the learner");
  return h("table", { id: "demo-list" },
    h("thead", {}, h("tr", {}, h("th", {}, "Name"), h("th", {}, "Steps"), h("th", {}, "Succeeded"), h("th", {}, "State"))),
    h("tbody", {}, ...demos.map((d) => h("tr", { "data-demo": d.id },
      h("td", {}, d.name), h("td", {}, String(d.length)), h("td", {}, d.success ? "yes" : "no"), h("td", {}, state(d))))));
}

/** Uploads the learner could not use: quarantined with the reason, the run went on without them. */
function rejectedDemos(demos: Demonstration[]): HTMLElement | null {
  const bad = demos.filter((d) => d.rejected);
  if (!bad.length) return null;
  return h("div", { class: "warning", id: "dash-rejected" },
    h("strong", {}, `${bad.length} demonstration${bad.length > 1 ? "s" : ""} rejected by the learner`),
    h("ul", {}, ...bad.map((d) => h("li", {}, `${d.name}: ${d.rejected_reason ?? "not usable"}`))));
}

/** Each teacher's answers against the true returns: agreement with the oracle, and B-Pref's
 * teacher model fitted to them (the rates by margin in the tooltip). */
function fitCells(fit: TeacherFit | null | undefined, gold: Gold | null | undefined): HTMLElement[] {
  const t = fitText(fit);
  return [h("td", { class: "num", "data-col": "Agrees with oracle" }, t.agreement),
    h("td", { class: "num", "data-col": "Gold" }, goldText(gold)),
    h("td", { class: "wide fit", "data-col": "Noise (B-Pref fit)", title: t.detail }, t.model)];
}

/** The gold gate's hold on a teacher, with the admin's two answers: release their held labels
 * to the learner, or drop them (kept in the record, never trained on). */
function holdCell(runId: number, t: Invited, shown: HTMLElement, refresh: () => Promise<void>): HTMLElement {
  const text = holdText(t);
  const cell = h("td", { class: "wide", "data-col": "Gold gate" }, text ?? "–");
  if (!t.held_at || t.hold_released_at) return cell;
  const act = (action: "release" | "drop-held", label: string, done: (n: number) => string) =>
    h("button", { class: "small", "data-action": action, onclick: async (e: Event) => {
      (e.currentTarget as HTMLButtonElement).disabled = true;
      const path = { run_id: runId, user_id: t.user_id };
      const { data, error } = action === "release"
        ? await api.POST("/api/runs/{run_id}/invites/{user_id}/release", { params: { path } })
        : await api.POST("/api/runs/{run_id}/invites/{user_id}/drop-held", { params: { path } });
      shown.textContent = data ? done(data.labels) : errorText(error);
      await refresh();
    } }, label);
  cell.append(" ", act("release", "Release", (n) => `${t.name}'s ${n} held labels go to the learner.`), " ",
    act("drop-held", "Drop held", (n) => `${t.name}'s ${n} held labels are dropped: never trained on.`));
  return cell;
}

/** The run's teachers, for its admin: invite one (the token shown once, with a copy button),
 * see how each labels, revoke an invitation (its token is refused from then on). */
function teachersBox(runId: number): { box: HTMLElement; refresh: () => Promise<void> } {
  const list = h("div", { id: "teacher-list" });
  const name = h("input", { type: "text", id: "invite-name", maxlength: 120, placeholder: "e.g. Ada", required: true });
  const role = h("select", { id: "invite-role" }, h("option", { value: "teacher" }, "teacher (a person)"),
    h("option", { value: "oracle" }, "oracle (a simulated teacher)"));
  const shown = h("div", { id: "invite-result", role: "status", "aria-live": "polite" });
  const pct = (x: number | null | undefined) => (x == null ? "–" : `${Math.round(x * 100)}%`);
  const refresh = async () => {
    const { data } = await api.GET("/api/runs/{run_id}/invites", { params: { path: { run_id: runId } } });
    if (!data) return;
    if (!data.length) {
      list.replaceChildren(h("p", { class: "muted" }, "Nobody is invited yet."));
      return;
    }
    // A withdrawn invitation stays listed, as revoked, with the labels and figures it left.
    list.replaceChildren(h("div", { class: "table-wrap" }, h("table", { class: "runs stack", id: "teachers" },
      h("thead", {}, h("tr", {}, ...["Name", "Role", "Labels", "Used", "Median time", "Can't tell", "Equal", "Agrees with oracle", "Gold", "Noise (B-Pref fit)", "Gold gate", ""].map((c) => h("th", {}, c)))),
      h("tbody", {}, ...data.map((t) => h("tr", { "data-user": t.user_id, class: t.revoked_at ? "revoked" : undefined },
        h("td", { class: "wide" }, t.name), h("td", { "data-col": "Role" }, t.role),
        h("td", { class: "num", "data-col": "Labels" }, String(t.labels)),
        h("td", { class: "num", "data-col": "Used", title: "labels the learner trains on: taken, less can't tell and gold answers" }, String(t.labels_used ?? 0)),
        h("td", { class: "num", "data-col": "Median time" }, t.median_seconds == null ? "–" : `${t.median_seconds.toFixed(1)} s`),
        h("td", { class: "num", "data-col": "Can't tell" }, pct(t.skip_rate)),
        h("td", { class: "num", "data-col": "Equal" }, pct(t.equal_rate)),
        ...fitCells(t.fit, t.gold),
        holdCell(runId, t, shown, refresh),
        h("td", { class: "wide" }, t.revoked_at ? h("span", { class: "status revoked", title: `since ${new Date(t.revoked_at).toLocaleString()}` }, "revoked")
          : h("button", { class: "small", "data-action": "revoke", onclick: async (e: Event) => {
            const b = e.currentTarget as HTMLButtonElement;
            b.disabled = true;
            b.textContent = "Revoking…";
            await api.DELETE("/api/runs/{run_id}/invites/{user_id}", { params: { path: { run_id: runId, user_id: t.user_id } } });
            shown.textContent = `${t.name}'s invitation is revoked: their token is refused from now on.`;
            await refresh();
          } }, "Revoke"))))))));
  };
  const invite = async (e: Event) => {
    e.preventDefault();
    const { data, error } = await api.POST("/api/runs/{run_id}/invites", {
      params: { path: { run_id: runId } }, body: { name: name.value.trim(), role: role.value as "teacher" | "oracle" },
    });
    if (!data) {
      shown.replaceChildren(h("span", { class: "error" }, errorText(error)));
      return;
    }
    const token = h("code", { id: "invite-token" }, data.token);
    const copy = h("button", { class: "small", type: "button", id: "invite-copy", onclick: async () => {
      await navigator.clipboard.writeText(data.token);
      copy.textContent = "Copied";
    } }, "Copy");
    shown.replaceChildren(`Token for ${data.name} (shown this once; they sign in with it): `, token, " ", copy);
    name.value = "";
    await refresh();
  };
  // The same rows with the run's settings around them, as a file to keep beside the run's data.
  const report = h("button", { type: "button", class: "small", id: "teachers-report", onclick: async () => {
    const { data, error } = await api.GET("/api/runs/{run_id}/teachers/report", { params: { path: { run_id: runId } } });
    if (!data) {
      shown.replaceChildren(h("span", { class: "error" }, errorText(error)));
      return;
    }
    saveFile(new Blob([JSON.stringify(data, null, 1)], { type: "application/json" }), `run-${runId}-teachers.json`);
  } }, "Download report (JSON)");
  const box = h("section", { class: "card", id: "teachers-card" }, h("h2", {}, "Teachers"),
    h("form", { class: "invite", onsubmit: (e: Event) => void invite(e) },
      h("label", { class: "field" }, h("span", {}, "Name"), name), h("label", { class: "field" }, h("span", {}, "Role"), role),
      h("button", { type: "submit", id: "invite" }, "Invite"), report),
    shown, list);
  return { box, refresh };
}

const DATASET_TITLES = {
  hf: "parquet tables of episodes, steps and answers: datasets.load_dataset reads it, ailp train --init-from starts from it",
  minari: "a Minari dataset (hdf5) with the answers in queries.parquet beside it",
  lerobot: "the LeRobot v3.0 layout (meta/, data/)",
} as const;

/** "Download policy" (admin): the trained actor as a TorchScript file, fetched with the token
 * (a plain link could not send it) and saved under the name the server gives. */
function policyDownload(runId: number): { box: HTMLElement; showBest(text: string | null): void } {
  const note = h("span", { class: "muted", id: "policy-note", role: "status" });
  const buttons = (["latest", "best"] as const).map((which) => {
    const label = which === "latest" ? "Download policy (latest evaluation)" : "Download best policy";
    const id = which === "latest" ? "policy-download" : "policy-best";
    const button: HTMLButtonElement = h("button", { type: "button", class: "small", id,
      title: which === "best" ? "The actor at the evaluation with the highest success rate (then return)" : undefined,
      onclick: () => void save(which, button) }, label);
    return button;
  });
  const datasets = (["hf", "minari", "lerobot"] as const).map((format) => {
    const button: HTMLButtonElement = h("button", { type: "button", class: "small", id: `dataset-${format}`,
      title: DATASET_TITLES[format], onclick: () => void save("latest", button, format) }, `Download dataset (${format})`);
    return button;
  });
  const save = async (which: "latest" | "best", button: HTMLButtonElement, format = "policy") => {
    button.disabled = true;
    note.textContent = "Exporting…";
    try {
      const r = await fetch(`/api/runs/${runId}/export?format=${format}&which=${which}`,
        { headers: { Authorization: `Bearer ${getToken() ?? ""}` } });
      if (!r.ok) {
        note.textContent = `Not exported: ${errorText(await r.json().catch(() => null))}`;
        return;
      }
      const name = /filename="?([^";]+)"?/.exec(r.headers.get("content-disposition") ?? "")?.[1] ?? `run-${runId}-policy.pt`;
      saveFile(await r.blob(), name);
      note.textContent = format === "policy"
        ? `Saved ${name}: load it with torch.jit.load(path); policy(obs) gives the action.`
        : `Saved ${name}: unzip it; ${DATASET_TITLES[format as keyof typeof DATASET_TITLES]}.`;
    } finally {
      button.disabled = false;
    }
  };
  return {
    box: h("p", {}, ...buttons, ...datasets, " ", note),
    showBest: (text) => {
      buttons[1].textContent = text ? `Download best policy (${text})` : "Download best policy";
      buttons[1].disabled = text === null; // nothing evaluated yet: there is no best
    },
  };
}

export async function dashboardPage(root: HTMLElement, runId: number, isAdmin = false): Promise<() => void> {
  const head = h("div", { class: "card" });
  const demoList = h("div", {});
  const teleop = teleopBox(runId, demoList);
  const live = CHARTS.map((c) => new LiveChart(c));
  const grid = h("div", { class: "charts" }, ...live.map((c) => c.box));
  const video = h("video", { class: "eval-clip", muted: true, loop: true, autoplay: true, playsinline: true, width: 320, height: 240 });
  const clipNote = h("p", { class: "muted", id: "eval-note" }, "No evaluation rendered yet.");
  // The best evaluation's clip (what "Download best policy" exports), once it differs from the latest.
  const bestVideo = h("video", { class: "eval-clip", id: "best-clip", muted: true, loop: true, autoplay: true, playsinline: true, width: 320, height: 240 });
  const bestNote = h("p", { class: "muted", id: "best-note" });
  const bestBox = h("div", { id: "best-box", hidden: true }, h("h3", {}, "Best evaluation"),
    h("div", { class: "clip-box eval" }, bestVideo), bestNote);
  const teachers = isAdmin ? teachersBox(runId) : null;
  const download = policyDownload(runId); // made once: a refresh must not drop its note
  mount(root, head, teleop.box, ...(teachers ? [teachers.box] : []), h("section", { class: "card" }, h("h2", {}, "Learning"), grid),
    h("section", { class: "card" }, h("h2", {}, "Latest evaluation of the policy"), h("div", { class: "clip-box eval" }, video), clipNote, bestBox));
  let bestId = -1;
  let clipId = -1;
  let refused = false;
  const refresh = async () => {
    if (refused) return;
    const [run, metrics, clip, best, demos] = await Promise.all([
      api.GET("/api/runs/{run_id}", { params: { path: { run_id: runId } } }),
      api.GET("/api/runs/{run_id}/metrics", { params: { path: { run_id: runId } } }),
      api.GET("/api/runs/{run_id}/evaluation-clip", { params: { path: { run_id: runId } } }),
      api.GET("/api/runs/{run_id}/evaluation-clip", { params: { path: { run_id: runId }, query: { which: "best" } } }),
      api.GET("/api/runs/{run_id}/demonstrations", { params: { path: { run_id: runId } } }),
    ]);
    if (run.response.status === 404 || run.response.status === 403) {
      // Said once; nothing polls a run this teacher cannot see.
      refused = true;
      mount(root, h("section", { class: "card", id: "dash-refused" }, h("h1", {}, "No such run"),
        h("p", {}, `Run #${runId} does not exist, or you have not been invited to it.`),
        h("p", {}, h("a", { href: "#/runs" }, "Back to the runs"))));
      return;
    }
    if (run.data) head.replaceChildren(h("h1", {}, `#${run.data.id} ${run.data.name}`), summary(run.data),
      ...(run.data.error ? [h("p", { class: "warning", id: "dash-error" }, run.data.error)] : []),
      ...[rejectedDemos(demos.data ?? [])].filter((x): x is HTMLElement => x !== null),
      h("p", {}, h("a", { href: `#/label/${runId}`, class: "button" }, "Label this run")),
      ...(isAdmin ? [download.box] : []));
    if (demos.data) demoList.replaceChildren(demoTable(demos.data));
    if (run.data) teleop.show(run.data.demonstrations_refused ?? null);
    if (metrics.data) {
      const series = metrics.data.series as Record<string, Points>;
      for (const c of live) c.update(series);
      download.showBest(bestText(series));
    }
    if (clip.data && clip.data.trajectory_id !== clipId) {
      clipId = clip.data.trajectory_id;
      video.src = clip.data.url;
      const outcome = clip.data.success == null ? "" : `: ${clip.data.success ? "success" : "not yet successful"}`;
      clipNote.textContent = `After ${clip.data.env_steps} environment steps${outcome}.`;
    }
    const bestClip = best.data ?? null;
    bestBox.hidden = bestClip === null || bestClip.trajectory_id === clip.data?.trajectory_id;
    if (bestClip && bestClip.trajectory_id !== bestId) {
      bestId = bestClip.trajectory_id;
      bestVideo.src = bestClip.url;
      const outcome = bestClip.success == null ? "" : `: ${bestClip.success ? "success" : "not successful"} in this rollout`;
      bestNote.textContent = `The policy kept as the best, after ${bestClip.env_steps} environment steps${outcome}.`;
    }
  };
  await refresh();
  if (refused) return () => undefined;
  await teachers?.refresh();
  const abort = new AbortController();
  let pending = false;
  void streamEvents(runId, () => {
    if (pending) return;
    pending = true;
    window.setTimeout(() => { pending = false; void refresh(); }, 1500);
  }, abort.signal).catch(() => undefined);
  const timer = window.setInterval(refresh, 10_000);
  return () => { abort.abort(); window.clearInterval(timer); for (const c of live) c.destroy(); };
}
