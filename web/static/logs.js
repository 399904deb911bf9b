// Telemetry logs tab: the .tlog files the app recorded (GET /api/logs), each with its .tlog, GPX and CSV download,
// and a replay at 1-20x with a time slider through the live view: its track and marker on the live map, and the live
// view's plots, messages list and telemetry grid fed from the log (GET /api/logs/{id}/replay.json) at the replay's
// time, the live boat's marker and track off the map, until the replay closes and they show the live boat again at
// once (app.js reads window.shore.replay and draws with window.shore.render). Below, the companion's
// engagement logs sent from the boat (GET /api/companion-logs), each with its trip, one plotted (cross-track, command,
// disturbance against time, cross-track along the route: uPlot) and drawn along its route on the map. An ES module of
// its own: it uses only the page's elements, Leaflet's global L, uPlot's global uPlot and the live view (window.shore).

const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"]/g, (ch) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[ch]);
const REFRESH_MS = 5000;
const R = { logs: [], timer: null, id: null, rows: [], columns: [], messages: [], states: [], track: [], line: null,
  marker: null, playing: false,
  speed: 5, t: 0, start: 0, end: 0, last: 0, raf: 0, unfollowed: false };
window.shoreLogs = R; // read by the browser tests
const C = { logs: [], shown: null, plots: {}, track: null, route: null };
window.shoreCompanionLogs = C; // read by the browser tests

function size(bytes) {
  if (bytes < 1024) return `${bytes} B`;
  if (bytes < 1024 * 1024) return `${(bytes / 1024).toFixed(1)} kB`;
  return `${(bytes / 1024 / 1024).toFixed(1)} MB`;
}

function duration(startIso, endIso) {
  if (!startIso) return "";
  const s = Math.max(0, (Date.parse(endIso) - Date.parse(startIso)) / 1000);
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = Math.floor(s % 60);
  return h ? `${h} h ${m} min` : m ? `${m} min ${sec} s` : `${sec} s`;
}

const when = (iso) => (iso ? iso.replace("T", " ").slice(0, 19) : "(empty)");

async function refresh() {
  let r;
  try {
    r = await fetch("/api/logs", { credentials: "same-origin" });
  } catch (e) {
    $("tlogs-status").textContent = `cannot reach the app: ${e.message}`;
    return;
  }
  if (!r.ok) {
    const body = await r.json().catch(() => ({}));
    $("tlogs-status").textContent = `logs: ${r.status} ${body.detail || ""}`;
    return;
  }
  const list = await r.json();
  R.logs = list.logs;
  const problems = [];
  if (list.error) problems.push(`RECORDING PROBLEM: ${list.error}`);
  if (list.dropped) problems.push(`${list.dropped} messages not recorded (queue full)`);
  const status = $("tlogs-status");
  status.textContent = problems.length ? problems.join("; ") : `${list.logs.length} logs in ${list.directory}, as of ${new Date().toLocaleTimeString()}`;
  status.classList.toggle("bad", problems.length > 0);
  $("tlogs-table").querySelector("tbody").innerHTML = list.logs.map((log) => {
    const base = `/api/logs/${encodeURIComponent(log.id)}`;
    const mission = log.mission ? `${esc(log.mission.name)} (${log.mission.id} v${log.mission.version})` : "";
    return `<tr data-id="${esc(log.id)}"><td>${when(log.start)}${log.recording ? " <b>recording</b>" : ""}${log.part ? ` part ${log.part}` : ""}</td>` +
      `<td>${log.system_id}</td><td>${duration(log.start, log.end)}</td><td>${size(log.size)}</td><td>${mission}</td>` +
      `<td><a href="${base}" download>.tlog</a> <a href="${base}/track.gpx" download>GPX</a> <a href="${base}/track.csv" download>CSV</a> ` +
      `<button class="small tlogs-replay" data-id="${esc(log.id)}">Replay</button></td></tr>`;
  }).join("");
}

function upTo(list, t, time) { // how many of list (in time order) are at or before t (binary search)
  let lo = 0, hi = list.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (time(list[mid]) <= t) lo = mid + 1; else hi = mid;
  }
  return lo;
}
const indexAt = (t) => Math.max(0, upTo(R.track, t, (p) => p.t) - 1); // the last position at or before t

function feedLiveView() { // the live view (plots over its history window, messages, telemetry grid, map) at the replay's time
  const S = window.shore;
  if (!S || !R.id) return;
  const windowS = (S.config && S.config.history_s) || 300;
  const time = (row) => row[0];
  const upto = upTo(R.rows, R.t, time);
  const row = upto ? R.rows[upto - 1] : null;
  S.replay = { id: R.id, t: R.t, rows: R.rows.slice(upTo(R.rows, R.t - windowS, time), upto),
    messages: R.messages.slice(0, upTo(R.messages, R.t, (m) => m.t)),
    values: row ? Object.fromEntries(R.columns.map((name, i) => [name, row[i]])) : null,
    state: R.states[upTo(R.states, R.t, (s) => s.t) - 1] || null };
  S.plotDirty = true;
  if (S.render) S.render(); // the grid and the map now, not at the next live frame
  const banner = $("plots-replay");
  banner.hidden = false;
  banner.textContent = `REPLAY at ${new Date(R.t * 1000).toLocaleTimeString()}: not the live boat`;
  banner.title = `the plots show the log ${R.id}`;
}

function show() {
  if (!R.id) return;
  feedLiveView();
  $("tlogs-slider").value = String(Math.round((R.t - R.start) * 10));
  let where = "no position yet";
  const i = indexAt(R.t), p = R.track[i];
  if (p && p.t <= R.t) {
    if (R.marker) R.marker.setLatLng([p.lat, p.lon]);
    const heading = p.hdg === null ? "" : `, heading ${p.hdg.toFixed(0)}°`;
    where = `${p.lat.toFixed(6)}, ${p.lon.toFixed(6)}, ${p.speed === null ? "—" : p.speed.toFixed(1)} m/s${heading} ` +
      `(point ${i + 1} of ${R.track.length})`;
  }
  $("tlogs-at").textContent = `${new Date(R.t * 1000).toISOString().replace("T", " ").slice(0, 23)} UTC: ${where}, ` +
    `${upTo(R.messages, R.t, (m) => m.t)} of ${R.messages.length} messages`;
}

function step(now) {
  if (!R.playing) return;
  R.t = Math.min(R.end, R.t + ((now - R.last) / 1000) * R.speed);
  R.last = now;
  show();
  if (R.t >= R.end) { pause(); return; }
  R.raf = requestAnimationFrame(step);
}

function play() {
  if (!R.id) return;
  if (R.t >= R.end) R.t = R.start;
  R.playing = true; R.last = performance.now();
  $("tlogs-play").textContent = "Pause";
  R.raf = requestAnimationFrame(step);
}

function pause() {
  R.playing = false; cancelAnimationFrame(R.raf);
  $("tlogs-play").textContent = "Play";
}

function closeReplay() { // the live view shows the live boat again
  pause();
  if (R.line) R.line.remove();
  if (R.marker) R.marker.remove();
  R.line = R.marker = R.id = null; R.track = []; R.rows = []; R.messages = []; R.states = [];
  $("tlogs-replay").hidden = true; $("plots-replay").hidden = true;
  if (window.shore) { // at once: the grid, the map and the plots show the live boat again
    window.shore.replay = null; window.shore.plotDirty = true;
    if (window.shore.render) window.shore.render();
  }
  if (R.unfollowed && window.shore && !window.shore.follow) $("follow").click(); // back to following the live boat
  R.unfollowed = false;
}

async function replay(id) {
  closeReplay();
  let r;
  try {
    r = await fetch(`/api/logs/${encodeURIComponent(id)}/replay.json`, { credentials: "same-origin" });
  } catch (e) {
    $("tlogs-status").textContent = `replay of ${id}: cannot reach the app: ${e.message}`;
    return;
  }
  if (!r.ok) {
    const body = await r.json().catch(() => ({}));
    $("tlogs-status").textContent = `replay of ${id}: ${r.status} ${body.detail || ""}`;
    return;
  }
  const data = await r.json();
  const col = Object.fromEntries(data.columns.map((name, i) => [name, i]));
  R.id = id; R.rows = data.rows; R.columns = data.columns; R.messages = data.messages; R.states = data.states;
  R.track = data.rows.filter((row) => row[col.lat] !== null).map((row) => ({ t: row[col.t], lat: row[col.lat],
    lon: row[col.lon], speed: row[col.speed_m_s], hdg: row[col.heading_deg] }));
  $("tlogs-replay").hidden = false;
  const sparse = data.interval_s > 0.25 ? `, one row every ${data.interval_s.toFixed(1)} s (long log)` : "";
  const left = data.messages_left_out ? ` (${data.messages_left_out} more not shown)` : "";
  $("tlogs-replay-title").textContent = `Replay of ${id}: ${R.track.length} positions${sparse}, ` +
    `${data.messages.length} messages${left}; the map, the plots and the Vehicle tab show the replay`;
  if (!data.rows.length) { R.id = null; return; }
  const t0 = data.rows[0][0], t1 = data.rows[data.rows.length - 1][0];
  R.t = R.start = t0; R.end = t1;
  $("tlogs-slider").max = String(Math.round((t1 - t0) * 10));
  const map = window.shore && window.shore.map;
  if (R.track.length && map) {
    const latlngs = R.track.map((p) => [p.lat, p.lon]);
    R.line = L.polyline(latlngs, { color: "#7b2cbf", weight: 4, dashArray: "6 6" }).addTo(map);
    R.marker = L.circleMarker(latlngs[0], { radius: 9, color: "#7b2cbf", fillOpacity: 0.9 }).addTo(map);
    R.unfollowed = window.shore.follow; // the live boat must not pull the map away from the replay
    if (R.unfollowed) $("follow").click();
    map.fitBounds(R.line.getBounds().pad(0.2));
  }
  show();
}

async function refreshCompanion() {
  const status = $("clogs-status");
  let r;
  try {
    r = await fetch("/api/companion-logs", { credentials: "same-origin" });
  } catch (e) {
    status.textContent = `cannot reach the app: ${e.message}`;
    return;
  }
  if (!r.ok) {
    const body = await r.json().catch(() => ({}));
    status.textContent = `companion logs: ${r.status} ${body.detail || ""}`;
    return;
  }
  const list = await r.json();
  C.logs = list.logs;
  status.textContent = `${list.logs.length} companion logs in ${list.directory}, as of ${new Date().toLocaleTimeString()}`;
  $("clogs-table").querySelector("tbody").innerHTML = list.logs.map((log) => {
    const trip = log.tlog ? `<button class="small clogs-trip" data-id="${esc(log.tlog)}" title="replay the trip ${esc(log.tlog)}">Replay trip</button> ` +
      `<a class="clogs-trip-plot" href="/api/companion-logs/trips/${encodeURIComponent(log.tlog)}/plot.png" target="_blank" rel="noopener" ` +
      `title="every engagement of the trip in one figure set (the companion's plot)">Trip plot</a>` : "none recorded";
    return `<tr data-id="${esc(log.id)}"><td>${when(log.start)}</td><td>${log.system_id}</td>` +
      `<td>${log.start ? duration(log.start, log.end) : ""}, ${log.rows} steps</td>` +
      `<td>${esc(log.backend || "?")}, ${log.path_length_m.toFixed(0)} m</td><td>${trip}</td>` +
      `<td><button class="small clogs-plot-button" data-id="${esc(log.id)}">Plot</button></td></tr>`;
  }).join("");
}

function closeCompanion() {
  for (const p of Object.values(C.plots)) p.destroy();
  C.plots = {};
  if (C.track) C.track.remove();
  if (C.route) C.route.remove();
  C.track = C.route = C.shown = null;
  $("clogs-view").hidden = true;
}

const timeAxis = { label: "time", time: true, value: (self, t) => (t === null || t === undefined ? "—" : new Date(t * 1000).toLocaleTimeString()) };
const routeAxis = { label: "along the route", time: false, unit: "m along the route",
  value: (self, d) => (d === null || d === undefined ? "—" : `${d.toFixed(1)} m`) };

function companionPlot(id, title, unit, label, stroke, xs, values, x = timeAxis) {
  const el = $(id);
  const opts = { title, width: Math.max(240, el.clientWidth - 4), height: 160, scales: { x: { time: x.time } },
    cursor: { drag: { x: false, y: false } },
    series: [{ label: x.label, value: x.value },
      { label, stroke, width: 2, value: (self, v) => (v === null || v === undefined ? "—" : `${v.toFixed(3)} ${unit}`) }],
    axes: [{ stroke: "#000", grid: { stroke: "#ccc" }, space: 80, label: x.unit }, { stroke: "#000", grid: { stroke: "#ccc" }, size: 55, label: unit }] };
  C.plots[id] = new uPlot(opts, [xs, values], el);
}

function alongRoute(distance, values) { // (distance, value) of the steps that have one, by distance (uPlot's x ascends)
  const pts = distance.map((d, i) => [d, values[i]]).filter(([d]) => d !== null).sort((a, b) => a[0] - b[0]);
  return [pts.map((p) => p[0]), pts.map((p) => p[1])];
}

async function plotCompanion(id) {
  closeCompanion();
  const status = $("clogs-status");
  const r = await fetch(`/api/companion-logs/${encodeURIComponent(id)}`, { credentials: "same-origin" });
  if (!r.ok) {
    const body = await r.json().catch(() => ({}));
    status.textContent = `companion log ${id}: ${r.status} ${body.detail || ""}`;
    return;
  }
  const log = await r.json();
  C.shown = log;
  $("clogs-view").hidden = false;
  $("clogs-title").textContent = `${log.id}: ${log.rows} steps, ${log.backend || "?"} back-end` +
    (log.tlog ? `, trip ${log.tlog}` : ", no trip recorded");
  const t = log.series.wall_time_s;
  companionPlot("clogs-xte", "cross-track error", "m", "cross-track", "#e00000", t, log.series.cross_track_m);
  companionPlot("clogs-cmd", "companion command", log.command_unit || "cmd", "command", "#000", t, log.series.command);
  companionPlot("clogs-dist", "disturbance estimate", "dist", "disturbance", "#7a2bb5", t, log.series.disturbance);
  const [along, xte] = alongRoute(log.series.route_distance_m, log.series.cross_track_m);
  $("clogs-along").hidden = !along.length; // a log without its sidecar has no route to be along
  if (along.length) companionPlot("clogs-along", "cross-track error along the route", "m", "cross-track", "#e00000", along, xte, routeAxis);
  const map = window.shore && window.shore.map;
  if (!map || !log.track.length) return;
  if (log.route.length) C.route = L.polyline(log.route, { color: "#0044cc", weight: 3, dashArray: "4 8" }).addTo(map);
  C.track = L.polyline(log.track, { color: "#e00000", weight: 4 }).addTo(map);
  if (window.shore.follow) $("follow").click(); // the live boat must not pull the map away from the log
  map.fitBounds(C.track.getBounds().pad(0.2));
}

// the selected boat's companion logs fetched over its link (POST /api/companion-logs/fetch), followed to its end
const kB = (n) => `${(n / 1024).toFixed(1)} kB`;
function fetchText(job) {
  const counts = `${job.fetched.length} fetched, ${job.already.length} already here, ${job.failed.length} failed`;
  if (job.state === "running") {
    const at = job.current ? `: ${job.current} ${kB(job.bytes_done)} of ${kB(job.bytes_total)}` : ": listing";
    return `fetching from boat ${job.system_id}${at} (${counts})`;
  }
  const why = [job.error, ...job.failed].filter(Boolean).join("; ");
  return `${job.state === "done" ? "fetched" : "FETCH FAILED"} from boat ${job.system_id} (${job.listed} on the boat): ${counts}${why ? `: ${why}` : ""}`;
}
async function fetchFromBoat() {
  const S = window.shore, status = $("clogs-fetch-status");
  if (!S || S.selected === null) { status.textContent = "no boat selected"; return; }
  const sid = S.selected, url = `/api/companion-logs/fetch?system_id=${sid}`;
  let r = await fetch(url, { method: "POST", credentials: "same-origin", headers: { "X-CSRF-Token": S.csrf } });
  let job = await r.json().catch(() => ({}));
  if (!r.ok) { status.textContent = `fetch from boat ${sid}: ${r.status} ${job.detail || ""}`; status.classList.add("bad"); return; }
  status.classList.remove("bad");
  $("clogs-fetch").disabled = true;
  try {
    for (let i = 0; i < 3600 && job.state === "running"; i++) { // bounded: an hour at one look a second
      status.textContent = fetchText(job);
      await new Promise((done) => setTimeout(done, 1000));
      try {
        r = await fetch(url, { credentials: "same-origin" });
        if (r.ok) job = await r.json();
      } catch (e) { status.textContent = `fetch from boat ${sid}: cannot reach the app (${e.message}); looking again`; }
    }
  } finally { $("clogs-fetch").disabled = false; }
  status.textContent = fetchText(job);
  status.classList.toggle("bad", job.state !== "done");
  refreshCompanion();
}
$("clogs-fetch").addEventListener("click", fetchFromBoat);

$("clogs-table").addEventListener("click", (e) => {
  const plot = e.target.closest("button.clogs-plot-button");
  if (plot) plotCompanion(plot.dataset.id);
  const trip = e.target.closest("button.clogs-trip");
  if (trip) replay(trip.dataset.id);
});
$("clogs-close").addEventListener("click", closeCompanion);
$("tlogs-refresh").addEventListener("click", () => { refresh(); refreshCompanion(); });
$("tlogs-table").addEventListener("click", (e) => {
  const button = e.target.closest("button.tlogs-replay");
  if (button) replay(button.dataset.id);
});
$("tlogs-play").addEventListener("click", () => (R.playing ? pause() : play()));
$("tlogs-close").addEventListener("click", closeReplay);
$("vehicle-replay-close").addEventListener("click", closeReplay);
$("tlogs-speed").addEventListener("change", (e) => { R.speed = Number(e.target.value); });
$("tlogs-slider").addEventListener("input", (e) => {
  if (!R.id) return;
  R.t = R.start + Number(e.target.value) / 10;
  show();
});
for (const tab of document.querySelectorAll(".tab")) {
  tab.addEventListener("click", () => {
    clearInterval(R.timer); R.timer = null;
    const both = () => { refresh(); refreshCompanion(); };
    if (tab.dataset.tab === "logs") { both(); R.timer = setInterval(both, REFRESH_MS); }
  });
}
