// Sign in with a username and password; the API's token is kept in localStorage.
import { api, session } from "../api.js";
import { h, showError } from "../ui.js";

export function render(main) {
  const user = h("input", { id: "login-user", autocomplete: "username", required: true });
  const pass = h("input", { id: "login-pass", type: "password", autocomplete: "current-password",
                            required: true });
  const form = h("form", { class: "card", style: "max-width:340px" },
    h("h1", {}, "Sign in"),
    h("label", { for: "login-user" }, "Username"), user,
    h("label", { for: "login-pass" }, "Password"), pass,
    h("p", {}, h("button", { type: "submit", id: "login-submit" }, "Sign in")),
    h("p", { class: "muted" }, "Accounts are created by an admin (paloc admin create-user)."));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      const answer = await api.post("/auth/login", { username: user.value, password: pass.value });
      session.token = answer.token;
      location.hash = "#/runs";
    } catch (error) {
      showError(error.status === 401 ? "wrong username or password" : error);
      pass.select();
    }
  });
  main.append(form);
}
