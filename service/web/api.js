// The job API, same origin: the key (when the server wants one) rides on every request.

const KEY = "hexapod-api-key";

export class ApiError extends Error {
  constructor(status, problem) {
    super(describe(status, problem));
    this.status = status;
    this.problem = problem;
  }
}

/** A problem+json body in words, with file, line and column for G-code errors. */
export function describe(status, p) {
  if (!p || typeof p !== "object") return `The server answered ${status}.`;
  let where = "";
  if (p.line != null) {
    where = ` (${p.file ? p.file + ", " : ""}line ${p.line}${p.column != null ? ", column " + p.column : ""})`;
  } else if (p.field) {
    where = ` (field ${p.field})`;
  }
  return `${p.title || "Error " + status}: ${p.detail || ""}${where}`;
}

export function apiKey() {
  return sessionStorage.getItem(KEY);
}

export function setApiKey(key) {
  if (key) sessionStorage.setItem(KEY, key);
  else sessionStorage.removeItem(KEY);
}

function headers(extra = {}) {
  const h = { ...extra };
  const key = apiKey();
  if (key) h["X-Api-Key"] = key;
  return h;
}

/** fetch with the key; throws ApiError with the problem in words unless 2xx. */
export async function call(path, options = {}) {
  const r = await fetch(path, { ...options, headers: headers(options.headers) });
  if (!r.ok) {
    let problem = null;
    try { problem = await r.json(); } catch { /* not JSON */ }
    throw new ApiError(r.status, problem);
  }
  return r;
}

export async function json(path, options = {}) {
  return (await call(path, options)).json();
}

/** JSON of a resource the server computes on demand: while it answers 202, ask again
 * after its Retry-After (429, busy with others: likewise). */
export async function computed(path, signal) {
  for (;;) {
    let r;
    try {
      r = await call(path, { signal });
    } catch (err) {
      if (!(err instanceof ApiError) || err.status !== 429) throw err;
      r = null;
    }
    if (r && r.status !== 202) return r.json();
    const wait = Number(r?.headers.get("Retry-After") || 2);
    await new Promise((done) => setTimeout(done, 1000 * wait));
    if (signal?.aborted) throw new DOMException("aborted", "AbortError");
  }
}

/**
 * Follow a server-sent event stream (fetch, so the key header goes with it).
 * onEvent(name, data) for each event; resolves when the stream ends.
 */
export async function follow(path, onEvent, signal) {
  const r = await call(path, { headers: { Accept: "text/event-stream" }, signal });
  const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += value;
    let cut;
    while ((cut = buffer.search(/\r?\n\r?\n/)) >= 0) {
      const chunk = buffer.slice(0, cut);
      buffer = buffer.slice(cut).replace(/^\r?\n\r?\n/, "");
      let name = "message";
      const data = [];
      for (const line of chunk.split(/\r?\n/)) {
        if (line.startsWith("event:")) name = line.slice(6).trim();
        else if (line.startsWith("data:")) data.push(line.slice(5).trimStart());
      }
      if (data.length) onEvent(name, JSON.parse(data.join("\n")));
    }
  }
}

/** Save a result: a plain link when no key is needed (the browser streams it), else a blob. */
export async function download(path, filename) {
  const a = document.createElement("a");
  a.download = filename;
  let url = path;
  if (apiKey()) url = URL.createObjectURL(await (await call(path)).blob());
  a.href = url;
  document.body.append(a);
  a.click();
  a.remove();
  if (url !== path) setTimeout(() => URL.revokeObjectURL(url), 60000);
}
