import "./style.css";
import { api, getToken, setToken, type Me } from "./api";
import { h } from "./dom";
import { dashboardPage } from "./pages/dashboard";
import { labelPage } from "./pages/label";
import { loginPage } from "./pages/login";
import { runsPage } from "./pages/runs";

const root = document.getElementById("app") as HTMLElement;
const nav = document.getElementById("nav") as HTMLElement;
let leave: (() => void) | undefined;
let me: Me | null = null;

function go(hash: string): void {
  if (location.hash === hash) void route();
  else location.hash = hash;
}

async function whoAmI(): Promise<Me | null> {
  if (!getToken()) return null;
  const { data } = await api.GET("/api/me");
  return data ?? null;
}

function renderNav(): void {
  nav.replaceChildren(
    h("a", { href: "#/runs" }, "Runs"),
    h("a", { href: "#/label" }, "Label"),
    h("span", { class: "who" }, me ? `${me.name} (${me.role})` : ""),
    h("button", { class: "small", id: "sign-out", onclick: () => { setToken(null); me = null; go("#/login"); } }, "Sign out"),
  );
  nav.hidden = !me;
}

async function route(): Promise<void> {
  leave?.();
  leave = undefined;
  me = me ?? (await whoAmI());
  renderNav();
  const hash = location.hash || "#/";
  if (!me || hash === "#/login") {
    if (hash !== "#/login") location.hash = "#/login";
    else loginPage(root, (h2) => { me = null; go(h2); });
    return;
  }
  let m: RegExpMatchArray | null;
  if ((m = hash.match(/^#\/runs\/(\d+)$/))) leave = await dashboardPage(root, Number(m[1]), me.role === "admin");
  else if ((m = hash.match(/^#\/label(?:\/(\d+))?$/))) leave = labelPage(root, m[1] ? Number(m[1]) : null);
  else leave = await runsPage(root, me.role === "admin");
}

window.addEventListener("hashchange", () => void route());
void route();
