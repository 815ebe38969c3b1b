import { api, errorText, setToken } from "../api";
import { h, mount } from "../dom";

export function loginPage(root: HTMLElement, go: (hash: string) => void): void {
  const input = h("input", { type: "password", id: "token", placeholder: "ailp_…", autocomplete: "off", required: true });
  const error = h("p", { class: "error", id: "login-error" });
  const form = h(
    "form",
    {
      class: "card narrow",
      onsubmit: async (e: Event) => {
        e.preventDefault();
        setToken(input.value.trim());
        const { data, error: err } = await api.GET("/api/me");
        if (!data) {
          setToken(null);
          error.textContent = errorText(err);
          return;
        }
        go(data.role === "admin" ? "#/runs" : "#/label");
      },
    },
    h("h1", {}, "AILP Teach"),
    h("p", {}, "Sign in with the token you were given (the admin's is printed when the service first starts)."),
    h("label", { for: "token" }, "Token"),
    input,
    h("button", { type: "submit", id: "sign-in" }, "Sign in"),
    error,
  );
  mount(root, form);
  input.focus();
}
