// Telemetry logs tab: the .tlog files the app recorded (GET /api/logs), each with its .tlog, GPX and CSV download,
// and a replay of its track on the live map at 1-20x with a time slider. An ES module of its own: it uses only the
// page's elements, Leaflet's global L and the live view's map (window.shore.map).

const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"]/g, (ch) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[ch]);
const REFRESH_MS = 5000;
const R = { logs: [], timer: null, track: [], line: null, marker: null, playing: false, speed: 5, t: 0, last: 0, raf: 0 };
window.shoreLogs = R; // read by the browser tests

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

function parseCsv(text) {
  const rows = text.trim().split("\n").slice(1);
  return rows.map((row) => {
    const c = row.split(",");
    return { t: Number(c[1]), lat: Number(c[2]), lon: Number(c[3]), speed: Number(c[5]), hdg: c[6] === "" ? null : Number(c[6]) };
  }).filter((p) => Number.isFinite(p.t) && Number.isFinite(p.lat) && Number.isFinite(p.lon));
}

function indexAt(t) { // last point at or before t (binary search)
  let lo = 0, hi = R.track.length - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (R.track[mid].t <= t) lo = mid; else hi = mid - 1;
  }
  return lo;
}

function show() {
  if (!R.track.length) return;
  const i = indexAt(R.t), p = R.track[i];
  R.marker.setLatLng([p.lat, p.lon]);
  $("tlogs-slider").value = String(Math.round((R.t - R.track[0].t) * 10));
  const heading = p.hdg === null ? "" : `, heading ${p.hdg.toFixed(0)}°`;
  $("tlogs-at").textContent = `${new Date(p.t * 1000).toISOString().replace("T", " ").slice(0, 23)} UTC: ` +
    `${p.lat.toFixed(6)}, ${p.lon.toFixed(6)}, ${p.speed.toFixed(1)} m/s${heading} (point ${i + 1} of ${R.track.length})`;
}

function step(now) {
  if (!R.playing) return;
  const end = R.track[R.track.length - 1].t;
  R.t = Math.min(end, R.t + ((now - R.last) / 1000) * R.speed);
  R.last = now;
  show();
  if (R.t >= end) { pause(); return; }
  R.raf = requestAnimationFrame(step);
}

function play() {
  if (!R.track.length) return;
  if (R.t >= R.track[R.track.length - 1].t) R.t = R.track[0].t;
  R.playing = true; R.last = performance.now();
  $("tlogs-play").textContent = "Pause";
  R.raf = requestAnimationFrame(step);
}

function pause() {
  R.playing = false; cancelAnimationFrame(R.raf);
  $("tlogs-play").textContent = "Play";
}

function closeReplay() {
  pause();
  if (R.line) R.line.remove();
  if (R.marker) R.marker.remove();
  R.line = R.marker = null; R.track = [];
  $("tlogs-replay").hidden = true;
}

async function replay(id) {
  closeReplay();
  const r = await fetch(`/api/logs/${encodeURIComponent(id)}/track.csv`, { credentials: "same-origin" });
  if (!r.ok) { $("tlogs-status").textContent = `track of ${id}: ${r.status}`; return; }
  R.track = parseCsv(await r.text());
  $("tlogs-replay").hidden = false;
  $("tlogs-replay-title").textContent = `Replay of ${id}: ${R.track.length} positions`;
  const map = window.shore && window.shore.map;
  if (!R.track.length || !map) return;
  const latlngs = R.track.map((p) => [p.lat, p.lon]);
  R.line = L.polyline(latlngs, { color: "#7b2cbf", weight: 4, dashArray: "6 6" }).addTo(map);
  R.marker = L.circleMarker(latlngs[0], { radius: 9, color: "#7b2cbf", fillOpacity: 0.9 }).addTo(map);
  if (window.shore.follow) $("follow").click(); // the live boat must not pull the map away from the replay
  map.fitBounds(R.line.getBounds().pad(0.2));
  $("tlogs-slider").max = String(Math.round((R.track[R.track.length - 1].t - R.track[0].t) * 10));
  R.t = R.track[0].t;
  show();
}

$("tlogs-refresh").addEventListener("click", refresh);
$("tlogs-table").addEventListener("click", (e) => {
  const button = e.target.closest("button.tlogs-replay");
  if (button) replay(button.dataset.id);
});
$("tlogs-play").addEventListener("click", () => (R.playing ? pause() : play()));
$("tlogs-close").addEventListener("click", closeReplay);
$("tlogs-speed").addEventListener("change", (e) => { R.speed = Number(e.target.value); });
$("tlogs-slider").addEventListener("input", (e) => {
  if (!R.track.length) return;
  R.t = R.track[0].t + Number(e.target.value) / 10;
  show();
});
for (const tab of document.querySelectorAll(".tab")) {
  tab.addEventListener("click", () => {
    clearInterval(R.timer); R.timer = null;
    if (tab.dataset.tab === "logs") { refresh(); R.timer = setInterval(refresh, REFRESH_MS); }
  });
}
