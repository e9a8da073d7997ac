#include "http/pages.h"

namespace shearjam {

namespace {

std::string escape(const std::string& s) {
    std::string out;
    for (char c : s) {
        switch (c) {
            case '&': out += "&amp;"; break;
            case '<': out += "&lt;"; break;
            case '>': out += "&gt;"; break;
            case '"': out += "&quot;"; break;
            case '\'': out += "&#39;"; break;
            default: out += c;
        }
    }
    return out;
}

const char* kStyle = R"CSS(
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.3em; } h2 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; } td, th { padding: 2px 8px; border-bottom: 1px solid #ddd; text-align: right; }
th { background: #f4f4f4; } pre { background: #f8f8f8; padding: 8px; max-height: 24em; overflow: auto; }
#error { color: #b00; white-space: pre-wrap; } nav a { margin-right: 1em; }
td.cell { text-align: center; font-weight: bold; min-width: 3em; }
td.phase-J { background: #cfe8ff; } td.phase-SJ { background: #d8f5d0; } td.phase-F { background: #ffe6c2; }
td.phase-UJ { background: #eee; }
svg text { font-size: 11px; } .muted { color: #777; }
)CSS";

std::string layout(const std::string& title, const std::string& body, const std::string& script) {
    return "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + escape(title) +
           " · shearjamd</title><style>" + kStyle + "</style></head><body>\n<nav><a href=\"/\">queue</a></nav>\n<h1>" +
           escape(title) + "</h1>\n<div id=\"error\"></div>\n" + body +
           "\n<script src=\"/static/app.js\"></script>\n<script>" + script + "</script>\n</body></html>\n";
}

}  // namespace

std::string queuePage() {
    return layout("queue",
                  "<p id=\"count\" class=\"muted\">loading…</p>\n"
                  "<table id=\"jobs\"><thead><tr><th>id</th><th>kind</th><th>state</th><th>done</th>"
                  "<th>cycle</th><th>ETA</th><th>parent</th><th>priority</th><th></th></tr></thead><tbody></tbody></table>\n"
                  "<p class=\"muted\">Refreshed every 2 s. Cancel asks the daemon (CancelJob); a sweep cancels its "
                  "unfinished points. A queued job's priority (−1000..1000, higher runs first) can be changed "
                  "(SetPriority); a sweep's goes to its queued points.</p>",
                  "queueMain();");
}

std::string jobPage(uint64_t id) {
    const std::string n = std::to_string(id);
    return layout("job " + n,
                  "<p>state <b id=\"state\">…</b> · <span id=\"progress\"></span></p>\n"
                  "<h2>σ(γ) loop</h2><p id=\"loop-status\" class=\"muted\">waiting for samples…</p>\n"
                  "<svg id=\"loop\" width=\"640\" height=\"420\" data-points=\"0\" data-samples=\"0\"></svg>\n"
                  "<h2>moduli</h2><div id=\"result\" class=\"muted\">when the job has finished</div>\n"
                  "<h2>provenance</h2><table id=\"provenance\"></table>\n"
                  "<h2>spec (every default filled in)</h2><pre id=\"spec\"></pre>",
                  "jobMain(\"" + n + "\");");
}

std::string sweepPage(uint64_t id) {
    const std::string n = std::to_string(id);
    return layout("sweep " + n,
                  "<p>state <b id=\"state\">…</b> · <span id=\"points\"></span></p>\n"
                  "<h2>phase diagram</h2><p class=\"muted\">J jammed, SJ shear jammed, F fragile, UJ unjammed; "
                  "* rests on an unconverged point; θ of the grid: <span id=\"grid-theta\"></span></p>\n"
                  "<table id=\"phase\"></table>\n<p id=\"seeds\" class=\"muted\"></p>\n"
                  "<h2>G′(γ0_I)</h2><svg id=\"moduli\" width=\"640\" height=\"420\" data-points=\"0\" "
                  "data-errorbars=\"0\"></svg>\n"
                  "<h2>G′0(φ)</h2><svg id=\"g0\" width=\"640\" height=\"360\" data-points=\"0\" "
                  "data-errorbars=\"0\"></svg>\n"
                  "<p class=\"muted\">open triangles: below the noise floor (G′: drawn at the floor; G′0, which "
                  "counts such G′ as 0: drawn at the foot of the axis); open squares: negative (drawn at |G′|). "
                  "With several seeds each point is the mean over the seeds, its bar ± one standard error; a bar "
                  "reaching below zero runs to the foot of the log axis.</p>",
                  "sweepMain(\"" + n + "\");");
}

std::string statePage(uint64_t id) {
    const std::string n = std::to_string(id);
    return layout("state " + n,
                  "<p id=\"state-info\"></p>\n<p>download: <a id=\"dl-lammps\" href=\"/api/states/" + n +
                      "/lammps\">LAMMPS data</a> · <a id=\"dl-dump\" href=\"/api/states/" + n +
                      "/dump\">LAMMPS dump frame</a> (OVITO reads both)</p>\n"
                      "<h2>force chains</h2><svg id=\"chains\" width=\"640\" height=\"640\" data-disks=\"0\" "
                      "data-contacts=\"0\"></svg>\n<p class=\"muted\">Disks in grey; each contact a line from centre "
                      "to centre, its width and darkness proportional to the normal force.</p>",
                  "stateMain(\"" + n + "\");");
}

std::string loginPage(const std::string& message, const std::string& next) {
    return layout("sign in",
                  (message.empty() ? "" : "<p id=\"auth-error\" style=\"color:#b00\">" + escape(message) + "</p>\n") +
                      "<form method=\"post\" action=\"/login\"><input type=\"hidden\" name=\"next\" value=\"" +
                      escape(next) +
                      "\"><label>token <input type=\"password\" name=\"token\" autocomplete=\"current-password\">"
                      "</label> <button>sign in</button></form>\n<p class=\"muted\">The token of the daemon's "
                      "--token-file. It is kept in a cookie for this browser session only.</p>",
                  "");
}

std::string errorPage(int status, const std::string& title, const std::string& message) {
    return layout(title, "<p id=\"http-error\" data-status=\"" + std::to_string(status) + "\">" + std::to_string(status) +
                             ": " + escape(message) + "</p>",
                  "");
}

const std::string& appScript() {
    static const std::string js = R"JS("use strict";
const $ = (id) => document.getElementById(id);
const SVGNS = "http://www.w3.org/2000/svg";
const TERMINAL = ["SUCCEEDED", "FAILED", "CANCELLED"];
const short = (e) => String(e).replace(/^(JOB_STATE_|JOB_KIND_|PHASE_|TYPE_)/, "");
const esc = (s) => String(s).replace(/[&<>"']/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[c]));
const num = (x, d = 4) => (x === undefined || x === null) ? "" : Number(x).toPrecision(d);
function showError(e) { $("error").textContent = String(e && e.message ? e.message : e); }
async function api(path, opts) {
  const r = await fetch(path, Object.assign({credentials: "same-origin"}, opts || {}));
  const body = await r.json().catch(() => ({error: r.statusText}));
  if (!r.ok) throw new Error(r.status + ": " + (body.error || r.statusText));
  return body;
}
function eta(s) {
  if (!s || s <= 0) return "";
  s = Math.round(s);
  return s >= 3600 ? Math.floor(s / 3600) + " h " + Math.round((s % 3600) / 60) + " min"
       : s >= 60 ? Math.floor(s / 60) + " min " + (s % 60) + " s" : s + " s";
}
const when = (ms) => Number(ms) > 0 ? new Date(Number(ms)).toISOString().replace("T", " ").slice(0, 19) + " UTC" : "";

// ---- plots: plain SVG, axes with units; on log axes negative values are marked at |y|, never dropped
function node(tag, attrs, parent) {
  const e = document.createElementNS(SVGNS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  if (parent) parent.appendChild(e);
  return e;
}
function ticks(lo, hi, log) {
  if (log) {
    const out = [];
    for (let p = Math.floor(Math.log10(lo)); p <= Math.ceil(Math.log10(hi)); p++) out.push(Math.pow(10, p));
    return out.filter((t) => t >= lo * 0.999 && t <= hi * 1.001);
  }
  const step = Math.pow(10, Math.floor(Math.log10((hi - lo) / 4 || 1)));
  const k = [1, 2, 5, 10].find((m) => (hi - lo) / (m * step) <= 6) * step;
  const out = [];
  for (let t = Math.ceil(lo / k) * k; t <= hi + 1e-12 * Math.abs(hi); t += k) out.push(t);
  return out;
}
// series: [{points: [[x, y, mark]], line: bool, color, label}]; mark: "" | "neg" | "below"
function plot(svg, series, opt) {
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  const W = Number(svg.getAttribute("width")), H = Number(svg.getAttribute("height"));
  const m = {l: 70, r: 120, t: 10, b: 45};
  const fx = opt.logx ? Math.log10 : (x) => x, fy = opt.logy ? Math.log10 : (y) => y;
  const drawable = (p) => isFinite(fx(p[0])) && (isFinite(fy(p[1])) || p[2] === "below");
  const all = series.flatMap((s) => s.points).filter(drawable);
  svg.dataset.points = String(all.length);
  svg.dataset.errorbars = "0";
  if (!all.length) { node("text", {x: W / 2, y: H / 2, "text-anchor": "middle"}, svg).textContent = "no data yet"; return; }
  // The y range covers the points and their bars' ends (a lower end at or below 0 on a log axis: not).
  const ys = all.flatMap((p) => [p[1], ...(p[3] ? [p[1] + p[3], p[1] - p[3]] : [])]).filter((y) => isFinite(fy(y)));
  let [x0, x1] = [Math.min(...all.map((p) => p[0])), Math.max(...all.map((p) => p[0]))];
  let [y0, y1] = ys.length ? [Math.min(...ys), Math.max(...ys)] : [1, 1];
  if (x0 === x1) { x0 = opt.logx ? x0 / 2 : x0 - 1; x1 = opt.logx ? x1 * 2 : x1 + 1; }
  if (y0 === y1) { y0 = opt.logy ? y0 / 2 : y0 - 1; y1 = opt.logy ? y1 * 2 : y1 + 1; }
  const X = (x) => m.l + (fx(x) - fx(x0)) / (fx(x1) - fx(x0)) * (W - m.l - m.r);
  const Y = (y) => H - m.b - (fy(y) - fy(y0)) / (fy(y1) - fy(y0)) * (H - m.t - m.b);
  node("rect", {x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b, fill: "none", stroke: "#888"}, svg);
  for (const t of ticks(x0, x1, opt.logx)) {
    node("line", {x1: X(t), x2: X(t), y1: H - m.b, y2: H - m.b + 4, stroke: "#888"}, svg);
    node("text", {x: X(t), y: H - m.b + 16, "text-anchor": "middle"}, svg).textContent = Number(t.toPrecision(3)).toString();
  }
  for (const t of ticks(y0, y1, opt.logy)) {
    node("line", {x1: m.l - 4, x2: m.l, y1: Y(t), y2: Y(t), stroke: "#888"}, svg);
    node("text", {x: m.l - 6, y: Y(t) + 4, "text-anchor": "end"}, svg).textContent = Number(t.toPrecision(3)).toString();
  }
  node("text", {x: (W - m.r + m.l) / 2, y: H - 8, "text-anchor": "middle"}, svg).textContent = opt.xlabel;
  node("text", {x: 14, y: (H - m.b) / 2, transform: `rotate(-90 14 ${(H - m.b) / 2})`, "text-anchor": "middle"}, svg).textContent = opt.ylabel;
  let bars = 0;
  series.forEach((s, i) => {
    // A below-noise value that is not drawable (0 on a log axis) sits at the foot of the axis.
    const pts = s.points.filter(drawable).map((p) => isFinite(fy(p[1])) ? p : [p[0], y0, p[2], p[3]]);
    for (const p of s.line ? [] : pts.filter((p) => p[3] > 0)) {
      const lo = p[1] - p[3], top = Y(p[1] + p[3]), foot = isFinite(fy(lo)) ? Y(Math.max(lo, y0)) : Y(y0);
      node("line", {class: "errorbar", x1: X(p[0]), x2: X(p[0]), y1: top, y2: foot, stroke: s.color}, svg);
      for (const y of [top, foot]) node("line", {x1: X(p[0]) - 3, x2: X(p[0]) + 3, y1: y, y2: y, stroke: s.color}, svg);
      ++bars;
    }
    if (s.line && pts.length > 1)
      node("polyline", {class: "series", points: pts.map((p) => X(p[0]).toFixed(1) + "," + Y(p[1]).toFixed(1)).join(" "),
                        fill: "none", stroke: s.color, "stroke-width": 1.2, opacity: s.opacity || 1}, svg);
    for (const p of s.line ? [] : pts) {
      const [cx, cy] = [X(p[0]), Y(p[1])];
      if (p[2] === "below") node("path", {class: "point below", d: `M${cx - 4},${cy - 3}L${cx + 4},${cy - 3}L${cx},${cy + 4}Z`, fill: "white", stroke: s.color}, svg);
      else if (p[2] === "neg") node("rect", {class: "point neg", x: cx - 3.5, y: cy - 3.5, width: 7, height: 7, fill: "white", stroke: s.color}, svg);
      else node("circle", {class: "point", cx, cy, r: 3.5, fill: s.color}, svg);
    }
    if (s.label) {
      node("rect", {x: W - m.r + 10, y: m.t + 8 + 16 * i, width: 10, height: 3, fill: s.color}, svg);
      node("text", {x: W - m.r + 24, y: m.t + 12 + 16 * i}, svg).textContent = s.label;
    }
  });
  svg.dataset.errorbars = String(bars);
}
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"];

// ---- the queue
async function refreshQueue() {
  if (editing) return;
  try {
    const d = await api("/api/jobs");
    const jobs = d.jobs || [];
    $("jobs").tBodies[0].innerHTML = jobs.slice().reverse().map((j) => {
      const st = short(j.state), kind = short(j.kind), p = j.progress || {};
      const link = kind === "SWEEP" ? "/sweep/" + j.id : "/job/" + j.id;
      return `<tr class="job" data-id="${j.id}" data-state="${st}"><td><a href="${link}">${j.id}</a></td>` +
        `<td>${esc(kind.toLowerCase())}</td><td class="state">${esc(st)}</td><td>${(100 * (p.fraction || 0)).toFixed(1)}%</td>` +
        `<td>${p.cycles_total ? p.cycle + "/" + p.cycles_total : ""}</td><td>${TERMINAL.includes(st) ? "" : eta(p.eta_seconds)}</td>` +
        `<td>${j.parent_id !== "0" ? j.parent_id : ""}</td>` +
        `<td>${reorderable(j) ? `<input type="number" min="-1000" max="1000" step="1" size="5" value="${j.priority}" ` +
          `data-priority-input="${j.id}"> <button data-priority="${j.id}">set</button>` : j.priority}</td>` +
        `<td>${TERMINAL.includes(st) ? "" : `<button data-cancel="${j.id}">cancel</button>`}</td></tr>`;
    }).join("");
    $("count").textContent = `${jobs.length} jobs, ${jobs.filter((j) => !TERMINAL.includes(short(j.state))).length} unfinished`;
    $("error").textContent = "";
  } catch (e) { showError(e); }
}
// SetPriority changes what waits: a queued job, or a sweep that has not finished (its queued points).
const reorderable = (j) => short(j.state) === "QUEUED" || (short(j.kind) === "SWEEP" && !TERMINAL.includes(short(j.state)));
let editing = false;  // a refresh would replace the number being typed
function queueMain() {
  document.addEventListener("click", async (ev) => {
    const d = ev.target.dataset || {};
    if (d.priority) {
      const input = document.querySelector(`input[data-priority-input="${d.priority}"]`);
      editing = false;
      try { await api(`/api/jobs/${d.priority}/priority?priority=${encodeURIComponent(input.value.trim())}`, {method: "POST"}); }
      catch (e) { showError(e); return; }
      return refreshQueue();
    }
    const id = d.cancel;
    if (!id || !window.confirm("cancel job " + id + "?")) return;
    try { await api(`/api/jobs/${id}/cancel`, {method: "POST"}); } catch (e) { showError(e); }
    refreshQueue();
  });
  document.addEventListener("focusin", (ev) => { if (ev.target.dataset && ev.target.dataset.priorityInput) editing = true; });
  document.addEventListener("focusout", (ev) => { if (ev.target.dataset && ev.target.dataset.priorityInput) editing = false; });
  refreshQueue();
  setInterval(refreshQueue, 2000);
}

// ---- one job: spec, provenance, progress (WatchJob), the loop (StreamLoop), moduli
function renderJob(job) {
  const p = job.progress || {};
  $("state").textContent = short(job.state) + (job.error ? ": " + job.error : "");
  $("progress").textContent = `${(100 * (p.fraction || 0)).toFixed(1)}%` + (p.cycles_total ? `, cycle ${p.cycle}/${p.cycles_total}` : "") +
    `, step ${p.step}` + (TERMINAL.includes(short(job.state)) ? "" : (p.eta_seconds > 0 ? ", ETA " + eta(p.eta_seconds) : ""));
  $("spec").textContent = JSON.stringify(job.spec, null, 2);
  const rows = [["kind", short(job.kind).toLowerCase()], ["spec hash", job.spec_hash], ["engine", job.engine_version],
    ["created", when(job.created_unix_ms)], ["started", when(job.started_unix_ms)], ["finished", when(job.finished_unix_ms)],
    ["attempts", job.attempts], ["parent sweep", job.parent_id !== "0" ? `<a href="/sweep/${job.parent_id}">${job.parent_id}</a>` : ""],
    ["depends on", (job.depends_on || []).join(", ")], ["priority", job.priority], ["samples stored", job.samples_stored],
    ["states", [job.final_state_id !== "0" ? `<a href="/state/${job.final_state_id}">final ${job.final_state_id}</a>` : "",
                ...(job.prepared || []).map((p) => `<a href="/state/${p.state_id}">φ = ${p.phi}: ${p.state_id}</a>`)].filter((x) => x).join(" ")]];
  $("provenance").innerHTML = rows.map(([k, v]) => `<tr><th>${k}</th><td style="text-align:left">${String(v).startsWith("<a") || k === "states" ? v : esc(v)}</td></tr>`).join("");
}
async function loadModuli(job) {
  try {
    const d = await api("/api/results?cycles=1" + (job.parent_id !== "0" ? "&sweep=" + job.parent_id : ""));
    const row = (d.rows || []).find((r) => r.job_id === job.id);
    if (!row) { $("result").textContent = "no result stored for this job"; return; }
    const q = row.quality || {};
    const flag = (b, text) => b ? ` <b>${text}</b>` : "";
    $("result").innerHTML = `<p id="result-row">G′ = ${num(row.storage_modulus)} k<sub>n</sub>${flag(q.storage_below_noise, "below noise")}, ` +
      `G″ = ${num(row.loss_modulus)} k<sub>n</sub>${flag(q.loss_below_noise, "below noise")}, η = ${num(row.viscosity)}, ` +
      `noise floor ${num(q.noise_floor, 2)}${flag(q.unconverged, "unconverged")}</p>` +
      `<table id="cycles"><thead><tr><th>cycle</th><th>probe</th><th>γ0</th><th>G′ [k<sub>n</sub>]</th><th>G″ [k<sub>n</sub>]</th><th>noise</th></tr></thead><tbody>` +
      (row.cycles || []).map((c) => `<tr><td>${c.cycle}</td><td>${c.probe ? "yes" : ""}</td><td>${num(c.gamma0, 3)}</td>` +
        `<td>${num(c.storage_modulus)}${c.storage_modulus < 0 ? " (negative)" : ""}</td><td>${num(c.loss_modulus)}${c.loss_modulus < 0 ? " (negative)" : ""}</td>` +
        `<td>${num(c.noise, 2)}</td></tr>`).join("") + "</tbody></table>";
  } catch (e) { showError(e); }
}
function followLoop(id) {
  const pts = [];
  let last = -1, ended = false, timer = null;
  const draw = () => {
    timer = null;
    const byCycle = new Map();
    for (const p of pts) { if (!byCycle.has(p[2])) byCycle.set(p[2], []); byCycle.get(p[2]).push(p); }
    const cycles = [...byCycle.keys()].sort((a, b) => a - b);
    // The cycles of the current amplitude only: a probe cycle (gamma0_F ~ 1e-4) beside the initial
    // cycles' loops would be a dot at the origin.
    const amp = (c) => Math.max(...byCycle.get(c).map((p) => Math.abs(p[0])));
    const now = cycles.length ? amp(cycles[cycles.length - 1]) : 0;
    const shown = cycles.filter((c) => amp(c) <= 3 * now && amp(c) >= now / 3);
    const stride = Math.max(1, Math.ceil(shown.reduce((n, c) => n + byCycle.get(c).length, 0) / 6000));
    plot($("loop"), shown.map((c, i) => ({points: byCycle.get(c).filter((_, k) => k % stride === 0), line: true,
      color: i === shown.length - 1 ? "#d62728" : "#1f77b4", opacity: i === shown.length - 1 ? 1 : 0.35,
      label: i === shown.length - 1 ? "cycle " + c : (i === 0 ? "earlier cycles" : "")})),
      {xlabel: "γ (shear strain)", ylabel: "σxy [kn]"});
    $("loop").dataset.samples = String(pts.length);
    $("loop-status").textContent = `${pts.length} samples` + (ended ? " (stream ended)" : " (live)") +
      (shown.length < cycles.length ? `; drawn: the ${shown.length} cycle(s) at the current amplitude` : "");
  };
  const open = () => {
    const es = new EventSource(`/events/loop/${id}?from=${last + 1}`);
    es.onmessage = (m) => { const s = JSON.parse(m.data); last = Number(s.seq); pts.push([s.gamma, s.shear_stress, s.cycle]); if (!timer) timer = setTimeout(draw, 250); };
    es.addEventListener("end", (m) => { ended = true; es.close(); const e = JSON.parse(m.data); if (e.code !== 0) showError("loop: " + e.error); draw(); });
    es.onerror = () => { if (!ended) { es.close(); setTimeout(open, 3000); } };  // resume gap-free after the last sample
  };
  open();
}
async function jobMain(id) {
  try {
    const job = await api(`/api/jobs/${id}`);
    renderJob(job);
    const osc = short(job.kind) === "OSCILLATION";
    if (osc) followLoop(id); else $("loop-status").textContent = "only oscillation jobs have a loop";
    if (TERMINAL.includes(short(job.state))) { if (osc) loadModuli(job); return; }
    const es = new EventSource(`/events/job/${id}`);
    es.onmessage = (m) => { const e = JSON.parse(m.data); renderJob(e.job); if (TERMINAL.includes(short(e.job.state)) && osc) loadModuli(e.job); };
    es.addEventListener("end", () => es.close());
  } catch (e) { showError(e); }
}

// ---- a state: its force chains (GetForceChains), downloads
async function stateMain(id) {
  try {
    const fc = await api(`/api/forces/${id}`);
    const info = fc.info, L = info.box_side, svg = $("chains");
    $("state-info").textContent = `${short(info.origin).replace("STATE_ORIGIN_", "").toLowerCase()} state of job ${info.job_id}: ` +
      `N = ${info.n}, φ = ${info.phi}, L = ${num(info.box_side)} d0, strain ${num(info.strain, 3)}`;
    const S = Number(svg.getAttribute("width")) - 20, k = S / L, Y = (y) => 10 + S - y * k;
    node("rect", {x: 10, y: 10, width: S, height: S, fill: "none", stroke: "#888"}, svg);
    fc.x.forEach((x, i) => node("circle", {class: "disk", cx: 10 + x * k, cy: Y(fc.y[i]), r: fc.diameter[i] * k / 2,
                                           fill: "#eee", stroke: "#bbb"}, svg));
    const cs = fc.contacts || [];
    const fmax = Math.max(1e-300, ...cs.map((c) => c.fn));
    const index = new Map(fc.id.map((pid, i) => [pid, i]));
    for (const c of cs) {
      const i = index.get(c.id_i);
      const [x0, y0] = [fc.x[i], fc.y[i]], [x1, y1] = [x0 - c.nx * c.r, y0 - c.ny * c.r];  // j's image next to i
      node("line", {class: "contact", x1: 10 + x0 * k, y1: Y(y0), x2: 10 + x1 * k, y2: Y(y1), stroke: "#000",
                    "stroke-width": (0.5 + 4 * c.fn / fmax).toFixed(2), opacity: (0.2 + 0.8 * c.fn / fmax).toFixed(2)}, svg);
    }
    svg.dataset.disks = String(fc.x.length);
    svg.dataset.contacts = String(cs.length);
  } catch (e) { showError(e); }
}

// ---- a sweep: the phase grid filling in (with several seeds: each cell's most frequent phase and
// its fraction, "J 5/5"), G'(gamma0_I) per phi and G'0(phi) (several seeds: mean ± SE)
const phaseName = (text) => String(text).split(" ")[0];
function phaseGrid(d, multi) {
  // One seed: the labels. Several: the cells, each seed classified on its own (GetPhaseDiagram).
  const items = multi ? (d.cells || []) : (d.labels || []);
  const phis = [...new Set(items.map((l) => l.phi))].sort((a, b) => a - b);
  const gammas = [...new Set(items.map((l) => l.gamma0_initial))].sort((a, b) => b - a);
  const at = new Map(items.map((l) => [l.phi + "/" + l.gamma0_initial, l]));
  $("phase").innerHTML = `<thead><tr><th>γ0_I \\ φ</th>${phis.map((p) => `<th>${p}</th>`).join("")}</tr></thead><tbody>` +
    gammas.map((g) => `<tr><th>${g}</th>` + phis.map((p) => {
      const l = at.get(p + "/" + g);
      if (!l) return `<td class="cell">.</td>`;
      const name = multi ? phaseName(l.text) : l.name, star = l.unconverged ? "*" : "";
      return multi ? `<td class="cell phase-${esc(name)}" data-phase="${esc(name)}" data-seeds="${l.seeds}" ` +
                     `title="J ${l.jammed}, SJ ${l.shear_jammed}, F ${l.fragile}, UJ ${l.unjammed}">${esc(l.text)}${star}</td>`
                   : `<td class="cell phase-${esc(name)}" data-phase="${esc(name)}">${esc(name)}${star}</td>`;
    }).join("") + "</tr>").join("") + "</tbody>";
}
// [x, y, mark, error]: a mean over seeds with its standard error, or one seed's value.
function modulusPoint(x, value, below, floor, error) {
  if (below) return [x, floor, "below"];  // noise: a bar around the floor would say nothing
  return [x, Math.abs(value), value < 0 ? "neg" : "", error];
}
async function sweepMain(id) {
  const refresh = async () => {
    try {
      const [job, d, res, ens] = await Promise.all([api(`/api/jobs/${id}`), api(`/api/phase/${id}`),
        api(`/api/results?sweep=${id}`), api(`/api/ensemble/${id}`)]);
      $("state").textContent = short(job.state) + (job.error ? ": " + job.error : "");
      $("points").textContent = `${d.points_finished}/${d.points_total} points finished`;
      const seeds = ens.seeds || [], multi = seeds.length > 1;
      phaseGrid(d, multi);
      $("seeds").textContent = multi ? `${seeds.length} seeds (${seeds.join(", ")}): each cell shows its most frequent phase ` +
        `and the fraction of the seeds in it; hover for all four counts` : "";
      const rows = multi ? (ens.rows || []) : (res.rows || []);
      const thetas = [...new Set(rows.map((r) => r.theta))].sort((a, b) => a - b);
      $("grid-theta").textContent = thetas.length ? "the classification combines every θ; G′ below at θ = " + thetas[0] : "";
      const byPhi = new Map();
      for (const r of rows.filter((r) => r.theta === thetas[0])) {
        let p;
        if (multi) {
          const g = r.storage_modulus || {};
          if (g.mean === undefined) continue;
          // Below noise when every seed was (their mean is noise); the bar is the seeds' spread.
          p = modulusPoint(r.gamma0_initial, g.mean, r.storage_below_noise === (r.seeds || []).length, r.noise_floor, g.standard_error);
        } else {
          const q = r.quality || {};
          p = modulusPoint(r.gamma0_initial, r.storage_modulus, q.storage_below_noise, q.noise_floor);
        }
        if (!byPhi.has(r.phi)) byPhi.set(r.phi, []);
        byPhi.get(r.phi).push(p);
      }
      const series = [...byPhi.keys()].sort((a, b) => a - b).flatMap((phi, i) => {
        const pts = byPhi.get(phi).sort((a, b) => a[0] - b[0]);
        return [{points: pts.filter((p) => !p[2]), line: true, color: COLORS[i % COLORS.length], label: "φ = " + phi},
                {points: pts, line: false, color: COLORS[i % COLORS.length]}];
      });
      plot($("moduli"), series, {xlabel: "γ0_I (initial strain amplitude)", ylabel: (multi ? "mean G′ [kn]" : "G′ [kn]"), logx: true, logy: true});
      // G'0(phi): one value per phi (every cell of a phi carries the same).
      const g0 = new Map();
      for (const c of multi ? (d.cells || []) : (d.labels || [])) {
        if (g0.has(c.phi)) continue;
        if (multi) {
          const e = c.storage_modulus_zero || {};
          if (e.mean !== undefined) g0.set(c.phi, e.mean > 0 ? [c.phi, e.mean, "", e.standard_error] : [c.phi, Math.abs(e.mean), e.mean < 0 ? "neg" : "below", e.standard_error]);
        } else {
          g0.set(c.phi, [c.phi, c.storage_modulus_zero, c.storage_modulus_zero_below_noise ? "below" : "", undefined]);
        }
      }
      const g0pts = [...g0.values()].sort((a, b) => a[0] - b[0]);
      plot($("g0"), [{points: g0pts.filter((p) => !p[2]), line: true, color: COLORS[0], label: multi ? "mean over seeds" : "G′0"},
                     {points: g0pts, line: false, color: COLORS[0]}],
           {xlabel: "φ (area fraction)", ylabel: "G′0 [kn]", logy: true});
      $("error").textContent = "";
      if (!TERMINAL.includes(short(job.state))) setTimeout(refresh, 3000);
    } catch (e) { showError(e); setTimeout(refresh, 5000); }
  };
  refresh();
}
)JS";
    return js;
}

}  // namespace shearjam
