// Resumable uploads with the API's tus 1.0.0 protocol. The upload URL is remembered per file
// (name, size, mtime) in localStorage, so a dropped connection or a reloaded page continues
// from the server's offset (HEAD) instead of starting over.
import { authHeaders } from "./api.js";

const TUS = { "Tus-Resumable": "1.0.0" };
const CHUNK = 16 * 1024 * 1024;
const RETRY_S = [1, 2, 4, 8, 15, 30];

export const EXTENSIONS = {
  sequence: [".bag", ".mcap", ".db3"],
  map: [".pcd", ".ply", ".las", ".laz", ".e57"],
};

export function kindOf(filename) {
  const lower = filename.toLowerCase();
  return Object.keys(EXTENSIONS).find((k) => EXTENSIONS[k].some((e) => lower.endsWith(e)));
}

const b64 = (text) => btoa(String.fromCharCode(...new TextEncoder().encode(text)));
const fileKey = (kind, file) => `paloc.tus:${kind}:${file.name}:${file.size}:${file.lastModified}`;
const sleep = (s) => new Promise((resolve) => setTimeout(resolve, s * 1000));

class Lost extends Error {}

async function call(method, url, headers = {}) {
  let response;
  try {
    response = await fetch(url, { method, headers: authHeaders({ ...TUS, ...headers }) });
  } catch { throw new Lost("connection lost"); }
  return response;
}

async function detail(response) {
  try { return (await response.json()).detail; } catch { return response.statusText; }
}

// One PATCH of file[offset:offset+CHUNK] with byte-level progress (fetch has none for uploads).
function patch(url, file, offset, onBytes) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("PATCH", url);
    for (const [k, v] of Object.entries(authHeaders({ ...TUS,
      "Upload-Offset": String(offset), "Content-Type": "application/offset+octet-stream" }))) {
      xhr.setRequestHeader(k, v);
    }
    xhr.upload.onprogress = (e) => onBytes(offset + e.loaded);
    xhr.onerror = xhr.ontimeout = xhr.onabort = () => reject(new Lost("connection lost"));
    xhr.onload = () => resolve(xhr);
    xhr.send(file.slice(offset, Math.min(offset + CHUNK, file.size)));
  });
}

async function create(kind, file, name) {
  const metadata = [["kind", kind], ["filename", file.name], ["name", name || file.name]]
    .map(([k, v]) => `${k} ${b64(v)}`).join(",");
  const response = await call("POST", "/api/v1/uploads",
    { "Upload-Length": String(file.size), "Upload-Metadata": metadata });
  if (response.status !== 201) throw new Error(`${file.name}: ${await detail(response)}`);
  return response.headers.get("Location");
}

async function serverOffset(url) {
  const response = await call("HEAD", url);
  if (!response.ok) return null; // unknown or finished upload: start a new one
  return Number(response.headers.get("Upload-Offset"));
}

// Upload ``file``; ``report({sent, total, status})`` is called as it goes. Resolves with the
// finished upload (state "complete"), rejects with a readable Error when it was rejected.
export async function upload(file, { kind, name, report }) {
  kind = kind || kindOf(file.name);
  if (!kind) {
    throw new Error(`${file.name}: not a sequence (${EXTENSIONS.sequence.join(" ")}) or map `
      + `(${EXTENSIONS.map.join(" ")}) file`);
  }
  const key = fileKey(kind, file);
  let url = localStorage.getItem(key);
  let offset = null;
  let failures = 0;
  let resumed = false;
  while (true) {
    try {
      if (url && offset === null) {
        offset = await serverOffset(url);
        if (offset === null) url = null;
        else if (offset > 0) resumed = true;
      }
      if (!url) {
        url = await create(kind, file, name);
        localStorage.setItem(key, url);
        offset = 0;
      }
      report({ sent: offset, total: file.size, resumed,
               status: resumed ? `resumed at ${offset} bytes` : "uploading" });
      resumed = false;
      while (offset < file.size) {
        const xhr = await patch(url, file, offset,
          (sent) => report({ sent, total: file.size, status: "uploading" }));
        if (xhr.status === 409) { offset = null; break; } // someone else moved it: ask again
        if (xhr.status !== 204) {
          let text = xhr.statusText;
          try { text = JSON.parse(xhr.responseText).detail || text; } catch { /* not JSON */ }
          throw new Error(`${file.name}: ${text}`);
        }
        offset = Number(xhr.getResponseHeader("Upload-Offset"));
        failures = 0;
      }
      if (offset === null) continue;
      break;
    } catch (error) {
      if (!(error instanceof Lost)) { localStorage.removeItem(key); throw error; }
      const wait = RETRY_S[Math.min(failures++, RETRY_S.length - 1)];
      report({ sent: offset || 0, total: file.size, lost: true,
               status: `connection lost; retrying in ${wait} s` });
      await sleep(wait);
      offset = null; // the server kept what arrived: resume from its offset
    }
  }
  report({ sent: file.size, total: file.size, status: "validating" });
  const info = await finished(url);
  localStorage.removeItem(key);
  if (info.state === "rejected") throw new Error(info.reason || `${file.name}: rejected`);
  return info;
}

async function finished(url) {
  for (let i = 0; ; i++) {
    const response = await call("GET", url);
    if (!response.ok) throw new Error(await detail(response));
    const info = await response.json();
    if (info.state !== "uploading") return info;
    await sleep(Math.min(0.2 * (i + 1), 2));
  }
}
