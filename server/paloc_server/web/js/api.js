// The REST API (/api/v1) with the signed-in user's token; every failure becomes an Error
// whose message is the server's one-line "detail" (or says the connection was lost).
const TOKEN_KEY = "paloc.token";
export const LOST_CONNECTION = "lost the connection to the server; check it is running and retry";

export const session = {
  get token() { return localStorage.getItem(TOKEN_KEY); },
  set token(value) {
    if (value) localStorage.setItem(TOKEN_KEY, value); else localStorage.removeItem(TOKEN_KEY);
  },
};

export class ApiError extends Error {
  constructor(message, status) { super(message); this.status = status; }
}

export function authHeaders(extra = {}) {
  return session.token ? { ...extra, Authorization: `Bearer ${session.token}` } : extra;
}

export async function request(method, path, { body, headers = {}, raw = false } = {}) {
  const init = { method, headers: authHeaders(headers) };
  if (body instanceof FormData) init.body = body;
  else if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers["Content-Type"] = "application/json";
  }
  let response;
  try {
    response = await fetch(`/api/v1${path}`, init);
  } catch {
    throw new ApiError(LOST_CONNECTION, 0);
  }
  if (response.status === 401 && path !== "/auth/login") {
    session.token = null;
    location.hash = "#/login";
  }
  if (!response.ok) {
    let detail = `${response.status} ${response.statusText}`;
    try { detail = (await response.json()).detail || detail; } catch { /* not JSON */ }
    throw new ApiError(typeof detail === "string" ? detail : JSON.stringify(detail),
                       response.status);
  }
  if (raw) return response;
  if (response.status === 204) return null;
  const type = response.headers.get("Content-Type") || "";
  return type.includes("json") ? response.json() : response.text();
}

export const api = {
  get: (path) => request("GET", path),
  post: (path, body) => request("POST", path, { body }),
  del: (path) => request("DELETE", path),
  text: async (path) => (await request("GET", path, { raw: true })).text(),
};
