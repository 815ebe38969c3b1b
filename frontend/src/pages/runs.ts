import { api, errorText, type Run, type RunCreate } from "../api";
import { h, mount } from "../dom";

function progressBar(run: Run): HTMLElement {
  const pct = Math.round(run.progress * 100);
  return h("div", { class: "progress", title: `${run.learning_steps} / ${run.steps} learning steps` },
    h("div", { class: "progress-fill", style: `width:${pct}%` }), h("span", {}, `${pct}%`));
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
  return h("tr", { "data-run": run.id },
    h("td", {}, h("a", { href: `#/runs/${run.id}` }, `#${run.id} ${run.name}`)),
    h("td", {}, run.task),
    h("td", {}, h("span", { class: `status ${run.status}` }, run.status)),
    h("td", {}, progressBar(run)),
    h("td", { class: "num", "data-labels": labels }, String(labels)),
    h("td", { class: "num" }, run.last_success == null ? "–" : `${Math.round(run.last_success * 100)}%`),
    h("td", {}, h("a", { href: `#/label/${run.id}`, class: "button small" }, "Label"), ...actions),
  );
}

function field(label: string, input: HTMLElement): HTMLElement {
  return h("label", { class: "field" }, h("span", {}, label), input);
}

async function createForm(onCreated: () => void): Promise<HTMLElement> {
  const { data: tasks } = await api.GET("/api/tasks");
  const task = h("select", { name: "task", id: "task" }, ...(tasks ?? []).map((t) => h("option", { value: t.name }, t.name)));
  const preview = h("img", { class: "task-preview", alt: "task preview", width: 160, height: 120 });
  const showPreview = () => (preview.src = `/tasks/${task.value}.png`);
  task.addEventListener("change", showPreview);
  showPreview();
  const num = (name: string, value: number, step = "1", min = "0") =>
    h("input", { type: "number", name, id: name, value, step, min });
  const inputs = {
    method: h("select", { name: "method", id: "method" }, h("option", { value: "ailp" }, "AILP"), h("option", { value: "sac" }, "SAC (true reward, reference)")),
    demos: num("demos", 1),
    demo_kind: h("select", { name: "demo_kind", id: "demo_kind" }, h("option", { value: "expert" }, "expert"), h("option", { value: "imperfect" }, "imperfect")),
    prefs_per_round: num("prefs_per_round", 20),
    query_interval: num("query_interval", 5000, "any", "1"),
    alpha: num("alpha", 1, "any"),
    steps: num("steps", 300000, "any", "1"),
    seed: num("seed", 0),
  };
  const advanced = h("textarea", { name: "config", id: "config", rows: 3, placeholder: '{"sac": {"batch_size": 256}}' });
  const error = h("p", { class: "error", id: "create-error" });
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
        const body: RunCreate = {
          task: task.value as RunCreate["task"],
          method: inputs.method.value as RunCreate["method"],
          demos: Number(inputs.demos.value),
          demo_kind: inputs.demo_kind.value as RunCreate["demo_kind"],
          prefs_per_round: Number(inputs.prefs_per_round.value),
          query_interval: Number(inputs.query_interval.value),
          alpha: Number(inputs.alpha.value),
          steps: Number(inputs.steps.value),
          seed: Number(inputs.seed.value),
          config,
        };
        const { data, error: err } = await api.POST("/api/runs", { body });
        if (!data) error.textContent = errorText(err);
        else onCreated();
      },
    },
    h("h2", {}, "New run"),
    h("div", { class: "create-grid" },
      h("div", {}, field("Task", task), preview),
      h("div", { class: "fields" },
        field("Method", inputs.method),
        field("Demonstrations", inputs.demos),
        field("Demonstrator", inputs.demo_kind),
        field("Preferences per round", inputs.prefs_per_round),
        field("Steps between rounds", inputs.query_interval),
        field("Alpha (preference weight)", inputs.alpha),
        field("Budget (learning steps)", inputs.steps),
        field("Seed", inputs.seed),
      ),
    ),
    h("details", {}, h("summary", {}, "Advanced config (JSON, any learner field)"), advanced),
    h("button", { type: "submit", id: "create" }, "Create run"),
    error,
  );
}

export async function runsPage(root: HTMLElement, isAdmin: boolean): Promise<() => void> {
  const body = h("tbody", { id: "runs-body" });
  const table = h("table", { class: "runs" },
    h("thead", {}, h("tr", {}, ...["Run", "Task", "Status", "Progress", "Labels", "Success", ""].map((c) => h("th", {}, c)))),
    body);
  const refresh = async () => {
    const { data } = await api.GET("/api/runs");
    body.replaceChildren(...(data ?? []).map((r) => runRow(r, isAdmin, refresh)));
  };
  const parts: Node[] = [h("section", { class: "card" }, h("h2", {}, "Runs"), table)];
  if (isAdmin) parts.unshift(await createForm(refresh));
  mount(root, ...parts);
  await refresh();
  const timer = window.setInterval(refresh, 3000);
  return () => window.clearInterval(timer);
}
