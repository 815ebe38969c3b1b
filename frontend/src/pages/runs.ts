import { api, errorText, type Run, type RunPage, type Setting } from "../api";
import { h, mount } from "../dom";
import { applies, buildBody, ownSections, parseValue } from "../logic/settings";
import { phaseFraction, phaseText } from "../logic/progress";

function progressBar(run: Run): HTMLElement {
  // The phase's own progress: pre-training fills the bar too, instead of sitting at 0 %.
  const done = run.status === "completed";
  const pct = Math.round((done ? 1 : phaseFraction(run)) * 100);
  return h("div", { class: "progress-cell" },
    h("div", { class: "progress", title: phaseText(run) },
      h("div", { class: "progress-fill", style: `width:${pct}%` }), h("span", {}, `${pct}%`)),
    h("div", { class: "progress-note" }, done ? "done" : phaseText(run)));
}

function runRow(run: Run, isAdmin: boolean, refresh: () => void): HTMLElement {
  const labels = Object.values(run.feedback?.labels ?? {}).reduce((a, b) => a + b, 0);
  const actions = isAdmin
    ? run.actions.map((a) => // what this status allows, from the service's run state machine
        h("button", {
          class: "small",
          "data-action": a,
          onclick: async () => {
            const path = `/api/runs/{run_id}/${a}` as "/api/runs/{run_id}/pause";
            await api.POST(path, { params: { path: { run_id: run.id } } });
            refresh();
          },
        }, a),
      )
    : [];
  // data-col names each cell where a phone shows the rows as cards (style.css, table.stack).
  return h("tr", { "data-run": run.id },
    h("td", { class: "wide" }, h("a", { href: `#/runs/${run.id}` }, `#${run.id} ${run.name}`)),
    h("td", { "data-col": "Task" }, run.task),
    h("td", { "data-col": "Status" }, h("span", { class: `status ${run.status}` }, run.status)),
    h("td", { class: "wide" }, progressBar(run)),
    h("td", { class: "num", "data-col": "Labels", "data-labels": labels }, String(labels)),
    h("td", { class: "num", "data-col": "Success" }, run.last_success == null ? "–" : `${Math.round(run.last_success * 100)}%`),
    h("td", { class: "wide actions" }, h("a", { href: `#/label/${run.id}`, class: "button small" }, "Label"), ...actions),
  );
}

function field(label: string, input: HTMLElement, help?: string): HTMLElement {
  return h("label", { class: "field", title: help }, h("span", {}, label), input);
}

/** An input for one setting, from its JSON Schema (kind, choices, range, default). */
function settingInput(s: Setting): HTMLInputElement | HTMLSelectElement {
  const schema = s.json_schema as { type?: string; enum?: string[]; minimum?: number; maximum?: number };
  const id = s.key.replace(/\./g, "-");
  if (schema.enum) {
    return h("select", { name: s.key, id }, ...schema.enum.map((v) =>
      h("option", { value: v, selected: v === s.default }, v)));
  }
  if (schema.type === "boolean") return h("input", { type: "checkbox", name: s.key, id, checked: s.default === true });
  if (schema.type === "integer" || schema.type === "number") {
    // A null default is the server's choice (the seed): blank, and left out of the request.
    return h("input", { type: "number", name: s.key, id, value: s.default == null ? "" : String(s.default),
      placeholder: s.default == null ? "auto" : undefined,
      step: schema.type === "integer" ? "1" : "any", min: schema.minimum, max: schema.maximum });
  }
  return h("input", { type: "text", name: s.key, id, value: Array.isArray(s.default) ? s.default.join(", ") : String(s.default ?? "") });
}

function label(s: Setting): string {
  const name = s.key.split(".").pop() ?? s.key;
  return name.replace(/_/g, " ").replace(/^./, (c) => c.toUpperCase());
}

async function createForm(onCreated: () => void): Promise<HTMLElement> {
  const [{ data: tasks }, { data: catalogue }] = await Promise.all([api.GET("/api/tasks"), api.GET("/api/methods")]);
  const methods = catalogue?.methods ?? [];
  const own = ownSections(methods);
  const task = h("select", { name: "task", id: "task" }, ...(tasks ?? []).map((t) => h("option", { value: t.name }, t.name)));
  const preview = h("img", { class: "task-preview", alt: "task preview", width: 160, height: 120 });
  const name = h("input", { type: "text", name: "name", id: "run-name", maxlength: 200 });
  const instructions = h("textarea", { name: "instructions", id: "instructions", rows: 2, maxlength: 500 });
  // The task's own sentence is the default; the admin may write the run's instead.
  const showPreview = () => {
    preview.src = `/tasks/${task.value}.png`;
    instructions.placeholder = (tasks ?? []).find((t) => t.name === task.value)?.goal ?? "";
    name.placeholder = `${task.value}-${method.value}`;
  };
  task.addEventListener("change", showPreview);
  const method = h("select", { name: "method", id: "method" },
    ...methods.map((m) => h("option", { value: m.name, title: m.summary }, m.label)));
  const summary = h("p", { class: "hint", id: "method-summary" });
  const inputs = new Map<Setting, HTMLInputElement | HTMLSelectElement>();
  const rows = new Map<Setting, HTMLElement>();
  const add = (s: Setting) => {
    const input = settingInput(s);
    inputs.set(s, input);
    const row = field(label(s), input, s.json_schema.description as string | undefined);
    row.dataset.setting = s.key;
    rows.set(s, row);
    return row;
  };
  const common = (catalogue?.common ?? []).filter((s) => s.key !== "task" && s.key !== "method").map(add);
  const sectionBoxes = new Map<string, HTMLElement>();
  for (const m of methods) {
    for (const s of m.settings) {
      if ([...inputs.keys()].some((k) => k.path === s.path)) continue; // shared by several methods
      const sec = s.section ?? "";
      if (!sectionBoxes.has(sec)) sectionBoxes.set(sec, h("fieldset", { "data-section": sec }, h("legend", {}, sec)));
      sectionBoxes.get(sec)!.append(add(s));
    }
  }
  const current = () => methods.find((m) => m.name === method.value) ?? methods[0];
  const showMethod = () => {
    const m = current();
    summary.textContent = m?.summary ?? "";
    for (const [s, row] of rows) row.hidden = m ? !applies(s, m, own) : false;
    for (const [sec, box] of sectionBoxes) box.hidden = !m?.sections.includes(sec.split(".")[0]);
  };
  method.addEventListener("change", showMethod);
  method.addEventListener("change", showPreview);
  showMethod();
  showPreview();
  const advanced = h("textarea", { name: "config", id: "config", rows: 3, placeholder: '{"sac": {"batch_size": 256}}' });
  const error = h("p", { class: "error", id: "create-error" });
  const created = h("p", { class: "created", id: "created", role: "status", "aria-live": "polite" });
  return h("form", {
      class: "card create",
      id: "create-run",
      onsubmit: async (e: Event) => {
        e.preventDefault();
        error.textContent = "";
        let config: Record<string, unknown> | undefined;
        try {
          config = advanced.value.trim() ? JSON.parse(advanced.value) : undefined;
        } catch {
          error.textContent = "Advanced config: not valid JSON";
          return;
        }
        const m = current();
        const values = new Map<Setting, ReturnType<typeof parseValue>>();
        for (const [s, input] of inputs) {
          if (!applies(s, m, own)) continue;
          const v = parseValue(s, input instanceof HTMLInputElement && input.type === "checkbox" ? input.checked : input.value);
          if (v !== null && typeof v === "object" && !Array.isArray(v)) {
            error.textContent = v.error;
            return;
          }
          values.set(s, v);
        }
        const body = buildBody(task.value, m, values as Map<Setting, Exclude<ReturnType<typeof parseValue>, { error: string }>>, own, config);
        if (name.value.trim()) body.name = name.value.trim();
        if (instructions.value.trim()) body.instructions = instructions.value.trim();
        const { data, error: err } = await api.POST("/api/runs", { body });
        created.replaceChildren();
        if (!data) {
          error.textContent = errorText(err);
          return;
        }
        created.replaceChildren(`Created run #${data.id} "${data.name}" (seed ${String(data.config?.seed ?? "?")}). `,
          h("a", { href: `#/runs/${data.id}` }, "Open its dashboard"), " or ",
          h("a", { href: `#/label/${data.id}` }, "label it"), ".");
        onCreated();
      },
    },
    h("h2", {}, "New run"),
    h("div", { class: "create-grid" },
      h("div", {}, field("Task", task), preview),
      h("div", { class: "fields" }, field("Method", method), summary, field("Name", name), ...common),
    ),
    field("Instructions for teachers: what “better” means (blank: the task's sentence)", instructions),
    h("details", { id: "method-settings" }, h("summary", {}, "Method settings"), ...sectionBoxes.values()),
    h("details", { id: "advanced" }, h("summary", {}, "Advanced config (JSON, any learner field)"), advanced),
    h("button", { type: "submit", id: "create" }, "Create run"),
    error, created,
  );
}

export async function runsPage(root: HTMLElement, isAdmin: boolean): Promise<() => void> {
  const body = h("tbody", { id: "runs-body" });
  const table = h("table", { class: "runs stack", id: "runs-table" },
    h("thead", {}, h("tr", {}, ...["Run", "Task", "Status", "Progress", "Labels", "Success", "Actions"].map((c) => h("th", {}, c)))),
    body);
  // The list comes a page at a time, newest first; each refresh reloads the pages shown so far.
  let pages = 1;
  const more = h("button", { class: "small", id: "runs-more", hidden: true,
    onclick: () => { pages += 1; void refresh(); } }, "Show older runs");
  const refresh = async () => {
    const rows: Run[] = [];
    let before: number | null = null;
    for (let i = 0; i < pages; i++) {
      const { data }: { data?: RunPage } = await api.GET("/api/runs", { params: { query: { before: before ?? undefined } } });
      if (!data) break;
      rows.push(...data.runs);
      before = data.next_before ?? null;
      if (before === null) break;
    }
    body.replaceChildren(...rows.map((r) => runRow(r, isAdmin, refresh)));
    more.hidden = before === null;
  };
  const parts: Node[] = [h("section", { class: "card" }, h("h1", {}, "Runs"), h("div", { class: "table-scroll" }, table),
    more)];
  if (isAdmin) parts.unshift(await createForm(refresh));
  mount(root, ...parts);
  await refresh();
  const timer = window.setInterval(refresh, 3000);
  return () => window.clearInterval(timer);
}
