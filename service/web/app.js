// The page: submit a program, follow its job, see where it goes wrong; jobs and machines.

import { ApiError, apiKey, call, computed, download, follow, json, setApiKey } from "./api.js";
import { LEG_COLOURS, LegPlot } from "./plot.js";
import { ToolpathView } from "./toolpath.js";
import { PlatformView } from "./view3d.js";
import { WorkspaceView } from "./workspace.js";

const $ = (id) => document.getElementById(id);
const TERMINAL = ["succeeded", "limits_violated", "failed", "cancelled"];
const LISTED_BYTES = 4 << 20; // programs up to this size are listed on the page
const LISTING_WINDOW = 400; // lines shown around the selected one in long programs

const state = { job: null, follow: null, frames: null, spans: [], sort: { key: "t_start", dir: 1 },
  lines: null, playing: false, time: 0, machines: [] };

const plot = new LegPlot($("legs-plot"), loadEnvelope, (t) => setTime(t));
const platform = new PlatformView($("platform-view"));
const machineView = new PlatformView($("machine-canvas"));
const workspaceView = new WorkspaceView($("workspace-view"));
const toolpath = new ToolpathView($("toolpath-view"));

function text(el, value) { el.textContent = value; return el; }
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  e.append(...children);
  return e;
}
function fmt(v, digits = 3) { return typeof v === "number" ? v.toFixed(digits) : String(v ?? ""); }

/** Report a failed request: the key panel on 401, else the message where it belongs. */
function failed(err, where) {
  if (err instanceof ApiError && err.status === 401) {
    $("key-panel").hidden = false;
    text($("key-error"), apiKey() ? "That key was refused." : "");
    $("api-key").focus();
  }
  text(where, err.message || String(err));
}

// -- machines ---------------------------------------------------------------------

async function loadMachines() {
  const { machines } = await json("/api/v1/machines");
  // the key (if any) was accepted: close its panel and clear its error before the lists fill
  $("key-panel").hidden = true;
  text($("submit-error"), "");
  state.machines = machines;
  for (const select of [$("machine"), $("machine-view")]) {
    const keep = select.value;
    select.replaceChildren(...machines.map((m) =>
      el("option", { value: m.name }, `${m.name}${m.source === "registered" ? " (registered)" : ""}`)));
    if (keep && machines.some((m) => m.name === keep)) select.value = keep;
  }
  await showMachine($("machine-view").value);
}

async function showMachine(name) {
  if (!name) return;
  const [detail, geometry] = await Promise.all([
    json(`/api/v1/machines/${encodeURIComponent(name)}`),
    json(`/api/v1/machines/${encodeURIComponent(name)}/geometry`),
  ]);
  const s = detail.spec;
  const facts = [
    ["Description", s.description || "—"],
    ["Legs", `${fmt(s.legs.retracted_mm, 1)} mm retracted, ${fmt(s.legs.stroke_mm, 1)} mm stroke`],
    ["Leg speed", `${fmt(s.legs.max_speed_mm_s, 1)} mm/s`],
    ["Leg acceleration", `${fmt(s.legs.max_accel_mm_s2, 0)} mm/s²`],
    ["Feed", `${fmt(s.motion.max_feed_mm_min, 0)} mm/min (rapid ${fmt(s.motion.rapid_mm_min, 0)})`],
    ["Acceleration", `${fmt(s.motion.max_accel_mm_s2, 0)} mm/s², ${fmt(s.motion.max_accel_deg_s2, 0)} °/s²`],
    ["Blend tolerance", `${s.motion.blend_tolerance_mm} mm`],
    ["Cycle", `${s.control.cycle_ms} ms`],
    ["Home pose", geometry.home_pose.map((v) => fmt(v, 1)).join(", ")],
    ["Tool tip", geometry.tool_tip.map((v) => fmt(v, 1)).join(", ") + " mm"],
  ];
  $("machine-facts").replaceChildren(...facts.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)]));
  machineView.setGeometry(geometry);
  showWorkspace(name).catch((err) => failed(err, $("workspace-facts")));
}

async function showWorkspace(name) {
  if (state.workspace) state.workspace.abort();
  const ctrl = new AbortController();
  state.workspace = ctrl;
  workspaceView.set(null);
  text($("workspace-facts"), "Mapping the workspace…");
  const r = await computed(`/api/v1/machines/${encodeURIComponent(name)}/workspace`, ctrl.signal);
  if (ctrl.signal.aborted) return;
  workspaceView.set(r);
  const b = r.largest_box_mm, c = r.largest_cylinder_mm;
  text($("workspace-facts"), `${(r.volume_mm3 / 1e6).toFixed(2)} L; largest box `
    + `${b.size.map((v) => v.toFixed(0)).join(" × ")} mm, largest cylinder Ø${(2 * c.radius).toFixed(0)} × `
    + `${c.height.toFixed(0)} mm; dexterous volume null from a tilt of ${fmt(r.dexterous_null_tilt_deg, 2)}°.`);
}

// -- submitting -------------------------------------------------------------------

async function submit(event) {
  event.preventDefault();
  const out = text($("submit-error"), "");
  const file = $("program").files[0];
  if (!file) return text(out, "Choose a program file first.");
  if (!$("machine").value) return text(out, "Choose a machine.");
  const form = new FormData();
  form.append("program", file, file.name);
  form.append("machine", $("machine").value);
  if ($("rate").value) form.append("rate", $("rate").value);
  if ($("strict").checked) form.append("strict", "true");
  if ($("fixture").value.trim()) form.append("fixture", $("fixture").value.trim());
  if ($("place").checked) form.append("place", "true");
  $("submit-form").querySelector("button[type=submit]").disabled = true;
  try {
    const job = await json("/api/v1/jobs", { method: "POST", body: form });
    await loadJobs();
    await openJob(job.id);
  } catch (err) {
    failed(err, out);
  } finally {
    $("submit-form").querySelector("button[type=submit]").disabled = false;
  }
}

function bindDrop() {
  const zone = $("drop");
  zone.addEventListener("dragover", (e) => { e.preventDefault(); zone.classList.add("over"); });
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (e) => {
    e.preventDefault();
    zone.classList.remove("over");
    const file = e.dataTransfer.files[0];
    if (!file) return;
    const files = new DataTransfer();
    files.items.add(file);
    $("program").files = files.files;
  });
}

// -- one job ------------------------------------------------------------------------

async function openJob(id) {
  if (state.follow) state.follow.abort();
  stop();
  state.job = null;
  $("job").hidden = false;
  $("job").dataset.ready = "false"; // "true" once the job's view is complete (a hook for tests)
  history.replaceState(null, "", `#job=${id}`);
  const job = await json(`/api/v1/jobs/${id}`);
  state.job = job;
  text($("job-name"), `${job.program.name} on ${job.machine}`);
  $("job").scrollIntoView({ block: "start" });
  showStatus(job);
  clearResults();
  if (TERMINAL.includes(job.status)) return finished(job);

  const ctrl = new AbortController();
  state.follow = ctrl;
  try {
    await follow(job.links.events, (name, data) => {
      if (data.id !== state.job?.id) return;
      showStatus({ ...state.job, ...data });
    }, ctrl.signal);
  } catch (err) {
    if (err.name === "AbortError") return;
    throw err;
  }
  if (state.job?.id === id) {
    const done = await json(`/api/v1/jobs/${id}`);
    state.job = done;
    showStatus(done);
    await finished(done);
    await loadJobs();
  }
}

function showStatus(job) {
  const s = $("job-status");
  text(s, `Status: ${job.status}`);
  s.className = job.status;
  const p = TERMINAL.includes(job.status) && job.status !== "cancelled" ? 1 : job.progress ?? 0;
  $("job-progress").value = p;
  const started = job.started_at ? Date.parse(job.started_at) : null;
  const end = job.finished_at ? Date.parse(job.finished_at) : Date.now();
  if (started) {
    const elapsed = (end - started) / 1000;
    const expected = p > 0.01 ? ` of about ${(elapsed / p).toFixed(1)} s` : "";
    text($("job-times"), TERMINAL.includes(job.status) ? `took ${elapsed.toFixed(1)} s`
      : `${elapsed.toFixed(1)} s${expected}`);
  } else {
    text($("job-times"), "waiting for a worker");
  }
}

function clearResults() {
  text($("job-verdict"), "");
  text($("job-placement"), "");
  $("downloads").replaceChildren();
  $("violations").querySelector("tbody").replaceChildren();
  text($("violations-caption"), "");
  $("listing").replaceChildren();
  text($("listing-note"), "");
  state.frames = null;
  state.spans = [];
}

async function finished(job) {
  await results(job);
  $("job").dataset.ready = "true";
}

async function results(job) {
  const verdict = $("job-verdict");
  if (job.status === "failed") {
    const e = job.error || {};
    const where = e.line != null ? ` (${e.file ? e.file + ", " : ""}line ${e.line}${e.column != null ? ", column " + e.column : ""})` : "";
    return text(verdict, `Failed: ${e.detail || e.title || "unknown error"}${where}`);
  }
  if (job.status === "cancelled") return text(verdict, "Cancelled.");
  const r = job.report;
  const n = r.violations.length;
  text(verdict, n ? `Does not fit: ${n} violation${n > 1 ? "s" : ""} over ${fmt(r.duration_s, 2)} s of motion (${r.samples.toLocaleString()} samples).`
    : `Fits: ${fmt(r.duration_s, 2)} s of motion, ${r.samples.toLocaleString()} samples at ${fmt(r.rate_hz, 0)} Hz, every limit kept.`);
  showPlacement(r);
  showDownloads(job);
  state.spans = r.violations;
  renderViolations();
  const [geometry] = await Promise.all([
    json(`/api/v1/machines/${encodeURIComponent(job.machine)}/geometry`),
    listing(job),
  ]);
  platform.setGeometry(geometry);
  await plot.reset(r.duration_s, state.spans);
  const [frames, path] = await Promise.all([
    json(`${job.links.frames}?points=600`), json(job.links.toolpath)]);
  state.frames = frames;
  toolpath.set(path, state.spans, geometry.stroke_mm);
  envelope(job, path);
  const slider = $("replay-time");
  slider.max = String(state.frames.t.length - 1);
  slider.value = "0";
  showFrame(0);
}

/** The machinable volume's sections around the path: at every tilt and turn it makes. */
async function envelope(job, path) {
  const tilt = Math.min(45, Math.ceil(path.tilt_deg * 2) / 2), yaw = Math.min(45, Math.ceil(path.yaw_deg));
  const q = new URLSearchParams({ tilt: String(tilt), yaw: String(yaw), tilt_steps: "0" });
  text($("toolpath-note"), "Mapping the machinable volume…");
  try {
    const r = await computed(`/api/v1/machines/${encodeURIComponent(job.machine)}/workspace?${q}`);
    if (state.job?.id !== job.id) return;
    toolpath.setEnvelope(r);
    text($("toolpath-note"), tilt || yaw ? `Sections of the points reachable at every tilt up to ${tilt}° and turn up to ±${yaw}°.`
      : "Sections of the machinable volume at the home orientation.");
  } catch (err) {
    failed(err, $("toolpath-note"));
  }
}

function showPlacement(report) {
  const f = (report.fixture || [0, 0, 0, 0]).map((v) => fmt(v, 3));
  const where = `X ${f[0]}, Y ${f[1]}, Z ${f[2]} mm, C ${f[3]}°`;
  const p = report.placement;
  if (p) {
    const least = fmt(100 * p.margins[p.binding], 1);
    text($("job-placement"), `Placed: the program's zero at ${where} on the plate; least margin ${least} % of its limit (${p.binding}), ${fmt(p.margin_mm, 2)} mm of stroke to spare${p.fits ? "" : "; no placement found fits"}.`);
  } else if (report.fixture && report.fixture.some((v) => v !== 0)) {
    text($("job-placement"), `Fixture: the program's zero at ${where} on the plate.`);
  }
}

function showDownloads(job) {
  const items = [["legs", "csv"], ["legs", "npy"], ["legs", "ndjson"], ["poses", "csv"],
    ["poses", "npy"], ["poses", "ndjson"]];
  const links = items.map(([what, kind]) => {
    const href = `${job.links[what]}?format=${kind}`;
    const name = `${job.id}-${what}.${kind}`;
    return el("a", { href, download: name, onclick: (e) => {
      if (!apiKey()) return;
      e.preventDefault();
      download(href, name).catch((err) => text($("job-verdict"), err.message));
    } }, `${what} ${kind.toUpperCase()}`);
  });
  const report = el("a", { href: job.links.report, download: `${job.id}-report.json`, onclick: (e) => {
    if (!apiKey()) return;
    e.preventDefault();
    download(job.links.report, `${job.id}-report.json`).catch((err) => text($("job-verdict"), err.message));
  } }, "report JSON");
  $("downloads").replaceChildren(...links, report);
}

// -- violations -----------------------------------------------------------------------

function renderViolations() {
  const { key, dir } = state.sort;
  const rows = [...state.spans].sort((a, b) => {
    const x = a[key] ?? -Infinity, y = b[key] ?? -Infinity;
    return (x < y ? -1 : x > y ? 1 : 0) * dir;
  });
  for (const th of $("violations").querySelectorAll("th")) {
    const k = th.querySelector("button").dataset.key;
    if (k === key) th.setAttribute("aria-sort", dir > 0 ? "ascending" : "descending");
    else th.removeAttribute("aria-sort");
  }
  text($("violations-caption"), rows.length ? `${rows.length} violation${rows.length > 1 ? "s" : ""}: select one to see it on the program and the plot.` : "No violations.");
  $("violations").querySelector("tbody").replaceChildren(...rows.map((s) => {
    const tr = el("tr", { tabindex: "0", "data-line": String(s.line) },
      el("td", {}, String(s.line)), el("td", {}, s.leg ?? (s.pair ? s.pair.join("–") : "—")),
      el("td", {}, s.quantity), el("td", {}, fmt(s.worst)), el("td", {}, fmt(s.limit)),
      el("td", {}, fmt(s.t_start)), el("td", {}, fmt(s.t_end)));
    const pick = () => selectSpan(s, tr);
    tr.addEventListener("click", pick);
    tr.addEventListener("keydown", (e) => {
      if (e.key === "Enter" || e.key === " ") { e.preventDefault(); pick(); }
    });
    return tr;
  }));
}

function selectSpan(span, tr) {
  for (const r of $("violations").querySelectorAll("tr.selected")) r.classList.remove("selected");
  tr.classList.add("selected");
  tr.setAttribute("aria-selected", "true");
  showLine(span.line);
  plot.highlight(span);
  toolpath.select(span);
  setTime(span.t_start);
}

// -- the program listing ------------------------------------------------------------------

async function listing(job) {
  if (job.program.size > LISTED_BYTES) {
    state.lines = null;
    return text($("listing-note"), `The program is ${(job.program.size / 1048576).toFixed(1)} MB: too large to list here; violations name their lines.`);
  }
  const body = await (await call(job.links.program)).text();
  state.lines = body.split(/\r?\n/);
  if (state.lines.at(-1) === "") state.lines.pop();
  renderListing(null);
}

function renderListing(line) {
  const lines = state.lines;
  if (!lines) return;
  let a = 0, b = lines.length;
  if (lines.length > LISTING_WINDOW * 2) {
    const at = line ?? 1;
    a = Math.max(0, at - 1 - LISTING_WINDOW / 2);
    b = Math.min(lines.length, a + LISTING_WINDOW);
    text($("listing-note"), `Lines ${a + 1}–${b} of ${lines.length}.`);
  }
  const ol = $("listing");
  ol.start = a + 1;
  ol.replaceChildren(...lines.slice(a, b).map((t, i) =>
    el("li", { "data-line": String(a + i + 1), class: a + i + 1 === line ? "hl" : "" }, t || " ")));
}

function showLine(line) {
  renderListing(line);
  const ol = $("listing");
  const li = ol.querySelector(`li[data-line="${line}"]`);
  if (li) ol.scrollTop = li.offsetTop - ol.clientHeight / 2; // the listing only, not the page
}

// -- replay ---------------------------------------------------------------------------------

function nearest(ts, t) {
  let lo = 0, hi = ts.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (ts[mid] < t) lo = mid + 1; else hi = mid;
  }
  return lo > 0 && t - ts[lo - 1] < ts[lo] - t ? lo - 1 : lo;
}

function showFrame(k) {
  const f = state.frames;
  if (!f || !f.t.length) return;
  state.time = f.t[k];
  platform.show({ plate: f.plate_joints[k], margin: f.margin_mm[k] });
  plot.setCursor(f.t[k]);
  toolpath.setTime(f.t[k]);
  $("replay-time").value = String(k);
  text($("replay-readout"), `t = ${f.t[k].toFixed(2)} s, line ${f.line[k]}`);
}

function setTime(t) {
  if (!state.frames) return;
  showFrame(nearest(state.frames.t, t));
}

function stop() {
  state.playing = false;
  $("play").setAttribute("aria-pressed", "false");
  text($("play"), "Play");
}

function play() {
  const f = state.frames;
  if (!f || state.playing) return stop();
  if (state.time >= f.t.at(-1)) state.time = 0;
  state.playing = true;
  $("play").setAttribute("aria-pressed", "true");
  text($("play"), "Pause");
  let last = performance.now();
  const tick = (now) => {
    if (!state.playing) return;
    const t = state.time + ((now - last) / 1000) * Number($("replay-speed").value);
    last = now;
    setTime(t);
    state.time = t;
    if (t >= f.t.at(-1)) return stop();
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}

function loadEnvelope(t0, t1, points) {
  const q = new URLSearchParams({ points: String(points) });
  if (t0 != null) q.set("t0", String(t0));
  if (t1 != null) q.set("t1", String(t1));
  return json(`${state.job.links.envelope}?${q}`);
}

// -- the jobs list ----------------------------------------------------------------------------

async function loadJobs() {
  const status = $("job-filter").value;
  const q = new URLSearchParams({ limit: "50" });
  if (status) q.set("status", status);
  const list = await json(`/api/v1/jobs?${q}`);
  $("job-list").querySelector("tbody").replaceChildren(...list.items.map(jobRow));
  clearTimeout(state.jobsTimer);
  if (list.items.some((j) => !TERMINAL.includes(j.status))) {
    state.jobsTimer = setTimeout(() => loadJobs().catch(() => {}), 2000);
  }
}

function jobRow(job) {
  const active = !TERMINAL.includes(job.status);
  const open = el("button", { type: "button", class: "plain", onclick: () => openJob(job.id).catch(showJobError) }, "Open");
  const act = el("button", { type: "button", class: "plain" }, active ? "Cancel" : "Delete");
  act.setAttribute("aria-label", `${active ? "Cancel" : "Delete"} ${job.program.name}`);
  open.setAttribute("aria-label", `Open ${job.program.name}`);
  act.addEventListener("click", async () => {
    if (!active && act.dataset.confirm !== "1") {
      act.dataset.confirm = "1";
      return text(act, "Confirm delete");
    }
    try {
      if (active) await call(`/api/v1/jobs/${job.id}/cancel`, { method: "POST" });
      else await call(`/api/v1/jobs/${job.id}`, { method: "DELETE" });
      if (!active && state.job?.id === job.id) $("job").hidden = true;
      await loadJobs();
    } catch (err) {
      showJobError(err);
    }
  });
  return el("tr", { "data-job": job.id },
    el("td", {}, new Date(job.created_at).toLocaleString()), el("td", {}, job.program.name),
    el("td", {}, job.machine), el("td", { class: `status-${job.status}` }, job.status),
    el("td", {}, open, " ", act));
}

function showJobError(err) {
  failed(err, $("job-verdict"));
}

// -- start ----------------------------------------------------------------------------------

async function start() {
  $("legend").replaceChildren(...LEG_COLOURS.map((colour, i) => {
    const chip = el("i", { "aria-hidden": "true" });
    chip.style.background = colour;
    return el("span", {}, chip, `leg ${i + 1}`);
  }));
  $("submit-form").addEventListener("submit", submit);
  bindDrop();
  $("key-form").addEventListener("submit", (e) => {
    e.preventDefault();
    setApiKey($("api-key").value.trim());
    init();
  });
  for (const b of $("violations").querySelectorAll("th button")) {
    b.addEventListener("click", () => {
      const key = b.dataset.key;
      state.sort = { key, dir: state.sort.key === key ? -state.sort.dir : 1 };
      renderViolations();
    });
  }
  $("zoom-in").addEventListener("click", () => plot.zoom(0.8));
  $("zoom-out").addEventListener("click", () => plot.zoom(1.25));
  $("zoom-reset").addEventListener("click", () => plot.setView(0, plot.duration));
  $("play").addEventListener("click", play);
  $("replay-time").addEventListener("input", (e) => { stop(); showFrame(Number(e.target.value)); });
  $("job-filter").addEventListener("change", () => loadJobs().catch(showJobError));
  $("jobs-refresh").addEventListener("click", () => loadJobs().catch(showJobError));
  $("machine-view").addEventListener("change", (e) => showMachine(e.target.value).catch((err) => failed(err, $("submit-error"))));
  await init();
}

async function init() {
  try {
    await loadMachines();
    await loadJobs();
    const m = location.hash.match(/^#job=([0-9a-f]{32})$/);
    if (m) await openJob(m[1]);
  } catch (err) {
    failed(err, $("submit-error"));
  }
}

window.addEventListener("hashchange", () => {
  const m = location.hash.match(/^#job=([0-9a-f]{32})$/);
  if (m && m[1] !== state.job?.id) openJob(m[1]).catch(showJobError);
});
window.addEventListener("unhandledrejection", (e) => {
  e.preventDefault();
  failed(e.reason, $("submit-error"));
});
start();
