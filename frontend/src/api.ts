/** The typed API client: types generated from the service's OpenAPI schema (npm run gen:api). */

import createClient from "openapi-fetch";
import type { components, paths } from "./api-schema";

export type Run = components["schemas"]["RunOut"];
export type RunPage = components["schemas"]["RunPage"];
export type QueryOut = components["schemas"]["QueryOut"];
export type NextQuery = components["schemas"]["NextQuery"];
export type LabelProgress = components["schemas"]["LabelProgress"];
/** A teacher's response as the API declares it (a discriminated union on `kind`). */
export type TeacherResponse = components["schemas"]["AnswerIn"]["response"];
export type Me = components["schemas"]["MeOut"];
export type Task = components["schemas"]["TaskOut"];
export type RunCreate = components["schemas"]["RunCreate"];
export type Methods = components["schemas"]["MethodsOut"];
export type Method = components["schemas"]["MethodOut"];
export type Setting = components["schemas"]["SettingOut"];
export type Demonstration = components["schemas"]["DemonstrationOut"];
export type TeacherFit = components["schemas"]["TeacherFitOut"];
export type Estimate = components["schemas"]["EstimateOut"];
export type Gold = components["schemas"]["GoldOut"];
export type Invited = components["schemas"]["InvitedOut"];
export type Explanation = components["schemas"]["ExplanationOut"];

const TOKEN_KEY = "ailp.token";

export function getToken(): string | null {
  return localStorage.getItem(TOKEN_KEY);
}

export function setToken(token: string | null): void {
  if (token) localStorage.setItem(TOKEN_KEY, token);
  else localStorage.removeItem(TOKEN_KEY);
}

export const api = createClient<paths>({ baseUrl: location.origin });
api.use({
  onRequest({ request }) {
    const t = getToken();
    if (t) request.headers.set("Authorization", `Bearer ${t}`);
    return request;
  },
});

/** The message of an API error body (FastAPI's `detail`, a string or a list). */
export function errorText(error: unknown): string {
  const detail = (error as { detail?: unknown } | undefined)?.detail;
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map((d: { loc?: unknown[]; msg?: string }) => `${(d.loc ?? []).slice(1).join(".")}: ${d.msg}`).join("; ");
  }
  return "request failed";
}

/** Server-sent events with the bearer token (EventSource cannot send headers). */
export async function streamEvents(
  runId: number,
  onEvent: (kind: string, data: Record<string, unknown>) => void,
  signal: AbortSignal,
): Promise<void> {
  const r = await fetch(`/api/runs/${runId}/events`, {
    headers: { Authorization: `Bearer ${getToken() ?? ""}` },
    signal,
  });
  if (!r.ok || !r.body) return;
  const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
  let buf = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buf += value;
    let i: number;
    while ((i = buf.indexOf("\n\n")) >= 0) {
      const block = buf.slice(0, i);
      buf = buf.slice(i + 2);
      let kind = "message";
      let data = "";
      for (const line of block.split("\n")) {
        if (line.startsWith("event: ")) kind = line.slice(7);
        else if (line.startsWith("data: ")) data += line.slice(6);
      }
      if (data) onEvent(kind, JSON.parse(data));
    }
  }
}
