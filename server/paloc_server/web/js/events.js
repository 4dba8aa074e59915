// Live run status from the server-sent event stream GET /api/v1/runs/events: one "run" event
// (the JSON of GET /runs/{id}) per change of state or progress, every visible run on connect.
// EventSource cannot send an Authorization header, so the token goes in ?token=. It reconnects
// by itself after a network error; a refused stream (401, proxy error) is reopened after a
// pause. The browser going offline leaves an open stream silent rather than failed, so that
// closes it too, and coming back online reopens it. A lost connection is shown in the banner
// until the stream is open again.
import { LOST_CONNECTION, api, session } from "./api.js";
import { clearBanner, showError } from "./ui.js";

const REOPEN_MS = 3000;

// Call onRun(run) for each event (only run runId's if given) until the returned stop() is called.
export function watchRuns(onRun, { runId } = {}) {
  let source = null, timer = null, stopped = false, failing = false;
  const lost = () => { failing = true; showError(LOST_CONNECTION); };
  const open = () => {
    const params = new URLSearchParams({ token: session.token || "" });
    if (runId) params.set("run_id", runId);
    source = new EventSource(`/api/v1/runs/events?${params}`);
    source.onopen = () => { if (failing) clearBanner(); failing = false; };
    source.addEventListener("run", async (event) => {
      try { await onRun(JSON.parse(event.data)); } catch (error) { showError(error); }
    });
    source.onerror = () => {
      if (stopped) return;
      lost();
      if (source.readyState === EventSource.CLOSED && navigator.onLine) {
        api.get("/users/me").catch(() => {}); // a 401 there goes back to the sign-in page
        timer = setTimeout(open, REOPEN_MS);
      }
    };
  };
  const offline = () => { clearTimeout(timer); source.close(); lost(); };
  const online = () => { clearTimeout(timer); source.close(); open(); };
  window.addEventListener("offline", offline);
  window.addEventListener("online", online);
  open();
  return () => {
    stopped = true;
    clearTimeout(timer);
    source.close();
    window.removeEventListener("offline", offline);
    window.removeEventListener("online", online);
  };
}
