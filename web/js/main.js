// Hash router: #/login, #/data, #/new, #/runs, #/run/<id>, #/compare?ids=1,2. Each page's
// render(main, params) may return a cleanup function (stops its polling) run on navigation.
import { api, session } from "./api.js";
import { clearBanner, h, showError } from "./ui.js";
import * as login from "./pages/login.js";
import * as data from "./pages/data.js";
import * as newRun from "./pages/new_run.js";
import * as runs from "./pages/runs.js";
import * as run from "./pages/run.js";
import * as compare from "./pages/compare.js";

const PAGES = { login, data, new: newRun, runs, run, compare };
let cleanup = null;

async function showUser() {
  const who = document.getElementById("who");
  who.replaceChildren();
  if (!session.token) return;
  try {
    const me = await api.get("/users/me");
    who.append(h("span", { id: "username" }, me.username),
      h("button", { class: "secondary", onclick: () => { session.token = null;
                                                        location.hash = "#/login"; } },
        "Sign out"));
  } catch { /* a 401 already redirected to the sign-in page */ }
}

async function route() {
  if (cleanup) { cleanup(); cleanup = null; }
  clearBanner();
  const [path, query] = location.hash.replace(/^#\/?/, "").split("?");
  const [name, arg] = path.split("/");
  const page = session.token ? PAGES[name] || runs : login;
  if (!session.token && name !== "login") { location.hash = "#/login"; return; }
  document.querySelectorAll("#nav a").forEach((a) =>
    a.classList.toggle("active", a.getAttribute("href") === `#/${name}`));
  document.getElementById("nav").hidden = !session.token;
  const main = document.getElementById("app");
  main.replaceChildren();
  main.dataset.ready = "0";
  try {
    cleanup = (await page.render(main, { id: arg, query: new URLSearchParams(query || "") }))
      || null;
  } catch (error) {
    showError(error);
  }
  main.dataset.page = name || "runs";
  main.dataset.ready = "1";
}

window.addEventListener("hashchange", () => { route(); showUser(); });
window.addEventListener("unhandledrejection", (event) => showError(event.reason));
route();
showUser();
