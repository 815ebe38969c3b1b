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

// Each navigation gets its own slot in the page and a number. A page that is still loading when
// the teacher moves on mounts into its detached slot (nobody sees it) and is left the moment it
// resolves, so it can never draw over the page that followed it or keep its keys.
let navigation = 0;

async function route(): Promise<void> {
  const mine = ++navigation;
  leave?.();
  leave = undefined;
  const who = me ?? (await whoAmI());
  if (mine !== navigation) return;
  me = who;
  renderNav();
  const hash = location.hash || "#/";
  const slot = h("div", { class: "page", "data-route": hash });
  root.replaceChildren(slot);
  const adopt = (left: () => void) => {
    if (mine === navigation) leave = left;
    else left();
  };
  if (!me || hash === "#/login") {
    if (hash !== "#/login") location.hash = "#/login";
    else loginPage(slot, (h2) => { me = null; go(h2); });
    return;
  }
  let m: RegExpMatchArray | null;
  if ((m = hash.match(/^#\/runs\/(\d+)$/))) adopt(await dashboardPage(slot, Number(m[1]), me.role === "admin"));
  else if ((m = hash.match(/^#\/label(?:\/(\d+))?$/))) adopt(labelPage(slot, m[1] ? Number(m[1]) : null));
  else adopt(await runsPage(slot, me.role === "admin"));
}

window.addEventListener("hashchange", () => void route());
void route();
