// Which run settings a method reads, and the RunCreate body from the form's values. The
// settings themselves (names, types, defaults, ranges, help) come from GET /api/methods,
// which derives them from the learner's RunConfig: nothing here restates one.
import type { Method, RunCreate, Setting } from "../api";

/** Sections that belong to particular methods (ldre, pebble, ...); the rest (sac, pretrain,
 * eval, the top level) apply to every method. */
export function ownSections(methods: Method[]): Set<string> {
  return new Set(methods.flatMap((m) => m.sections));
}

export function applies(setting: Setting, method: Method, own: Set<string>): boolean {
  const section = setting.section?.split(".")[0];
  return section == null || !own.has(section) || method.sections.includes(section);
}

type Value = string | number | boolean | number[] | null;

/** The typed value of an input's text for a setting's JSON Schema, or an error message. */
export function parseValue(setting: Setting, text: string | boolean): Value | { error: string } {
  const schema = setting.json_schema as { type?: string; enum?: string[] };
  if (typeof text === "boolean") return text;
  if (schema.enum) return text;
  if (schema.type === "integer" || schema.type === "number") {
    if (text.trim() === "" && setting.default == null) return null; // the server chooses
    const v = Number(text);
    if (text.trim() === "" || !Number.isFinite(v)) return { error: `${setting.key}: not a number` };
    if (schema.type === "integer" && !Number.isInteger(v)) return { error: `${setting.key}: not an integer` };
    return v;
  }
  if (schema.type === "array") {
    const parts = text.split(/[\s,]+/).filter((p) => p !== "").map(Number);
    if (!parts.length || parts.some((p) => !Number.isFinite(p))) return { error: `${setting.key}: a list of numbers` };
    return parts;
  }
  return text;
}

function same(a: unknown, b: unknown): boolean {
  return JSON.stringify(a) === JSON.stringify(b);
}

/** The body: top-level settings as given; a method's own ones under ``config`` (only those
 * changed from their defaults), laid over the advanced JSON. */
export function buildBody(
  task: string,
  method: Method,
  values: Map<Setting, Value>,
  own: Set<string>,
  advanced: Record<string, unknown> | undefined,
): RunCreate {
  const body: Record<string, unknown> = { task, method: method.name };
  const config: Record<string, unknown> = structuredClone(advanced ?? {});
  for (const [s, v] of values) {
    if (!applies(s, method, own) || v === null) continue;
    if (s.top_level) {
      body[s.key] = v;
      continue;
    }
    if (same(v, s.default)) continue;
    const path = s.path.split(".");
    let table = config;
    for (const part of path.slice(0, -1)) table = (table[part] ??= {}) as Record<string, unknown>;
    table[path[path.length - 1]] = v;
  }
  if (Object.keys(config).length) body.config = config;
  return body as RunCreate;
}
