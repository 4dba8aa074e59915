// Hash router: #/login, #/data, #/new, #/runs, #/run/<id>, #/compare?ids=1,2, #/benchmarks,
// #/benchmark/<id>?version=N, #/benchmark-compare/<id>?a=1&b=2. Each page's
// render(main, params) may return a cleanup function (closes its event stream) run on navigation.
import { api, session } from "./api.js";
import { clearBanner, h, setTitle, showError } from "./ui.js";
import * as login from "./pages/login.js";
import * as data from "./pages/data.js";
import * as newRun from "./pages/new_run.js";
import * as runs from "./pages/runs.js";
import * as run from "./pages/run.js";
import * as compare from "./pages/compare.js";
import * as benchmarks from "./pages/benchmarks.js";
import * as benchmark from "./pages/benchmark.js";
import * as benchmarkCompare from "./pages/benchmark_compare.js";

const PAGES = { login, data, new: newRun, runs, run, compare, benchmarks, benchmark,
                "benchmark-compare": benchmarkCompare };
// The tab's title names the page (a run page refines it with its verdict once loaded).
const TITLES = { login: "Sign in", data: "Sequences & maps", new: "New run", runs: "Runs",
                 run: (id) => `Run #${id}`, compare: "Compare", benchmarks: "Benchmarks",
                 benchmark: (id) => `Benchmark #${id}`,
                 "benchmark-compare": "Compare submissions" };
let cleanup = null;
let generation = 0; // a newer navigation supersedes a page that is still loading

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
  const mine = ++generation;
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
  const key = session.token ? (PAGES[name] ? name : "runs") : "login";
  const title = TITLES[key];
  setTitle(typeof title === "function" ? title(arg) : title);
  main.dataset.page = name || "runs";
  main.dataset.ready = "0";
  main.setAttribute("aria-busy", "true");
  const loading = h("p", { class: "loading muted", id: "page-loading", role: "status" },
    "Loading…");
  const box = h("div");
  main.append(loading, box);
  let stop = null;
  try {
    stop = await page.render(box, { id: arg, query: new URLSearchParams(query || "") });
  } catch (error) {
    if (mine === generation) showError(error);
  }
  if (mine !== generation) { if (stop) stop(); box.remove(); return; }
  loading.remove();
  main.removeAttribute("aria-busy");
  cleanup = stop || null;
  main.dataset.ready = "1";
}

window.addEventListener("hashchange", () => { route(); showUser(); });
window.addEventListener("unhandledrejection", (event) => showError(event.reason));
route();
showUser();
