/* usv-shore page: login, live view over one WebSocket, map + mission editor, plots, commands, emergency stop.
   Plain browser JavaScript, no build step. Everything the page does goes through the REST API or /api/live. */
"use strict";

const $ = (id) => document.getElementById(id);
const S = {
  me: null, csrf: null, config: null, ws: null, wsBackoff: 500, frames: 0, lastFrameAt: 0,
  vehicles: {}, selected: null, columns: [], history: {}, logRevision: -1,
  mission: newMission(), addMode: false, follow: true,
  map: null, boatMarkers: {}, track: null, line: null, wpLayer: null, fenceLayer: null, gridLayer: null, gridOrigin: null,
  plots: {}, plotDirty: false, audio: null, alarmOn: false, press: null, loadedAt: Date.now(),
  held: {}, heldLayer: null, heldFetching: {}, // the mission each boat holds (GET .../mission/held), by system id
};
window.shore = S; // read by the browser tests
S.render = () => render(); // a .tlog replay (web/static/logs.js) draws the grid and the map at once
// a mission as the editor holds it; its own geofence and rally points ride along unchanged through load, edit and save
function newMission(d, extra) {
  d = d || {};
  return { id: null, version: null, name: "", ...extra, home: d.home || null, waypoints: (d.waypoints || []).map((w) => ({ ...w })),
    fence: d.fence || { polygons: [], circles: [] }, rally: d.rally || [] };
}

// ---------------------------------------------------------------- REST
async function api(method, path, body, isForm) {
  const headers = {};
  if (S.csrf && method !== "GET") headers["X-CSRF-Token"] = S.csrf;
  let payload;
  if (isForm) payload = body;
  else if (body !== undefined) { headers["Content-Type"] = "application/json"; payload = JSON.stringify(body); }
  const r = await fetch(path, { method, headers, body: payload, credentials: "same-origin" });
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (e) { data = text; }
  if (!r.ok) {
    let detail = data && data.detail !== undefined ? data.detail : text || r.statusText;
    const fields = Array.isArray(detail) ? detail.map((d) => fieldOf(d.loc || [])) : [];
    if (Array.isArray(detail)) detail = detail.map((d, i) => `${fields[i].text}: ${d.msg}`).join("; ");
    const err = new Error(`${r.status}: ${detail}`); err.status = r.status; err.fields = fields; throw err;
  }
  return data;
}
// a pydantic loc as the page names it: ["body", "document", "waypoints", 0, "speed_m_s"] is "waypoint 1: speed (m/s)"
// (1-based, as the table counts), with the waypoint index and field kept to highlight them in the table
const FIELD_NAMES = { speed_m_s: "speed (m/s)", lat: "latitude", lon: "longitude", home: "home", name: "name", waypoints: "waypoints" };
function fieldOf(loc) {
  const parts = loc[0] === "body" || loc[0] === "query" || loc[0] === "path" ? loc.slice(1) : loc.slice();
  if (parts[0] === "document") parts.shift();
  let waypoint = null; const words = [];
  for (let i = 0; i < parts.length; i++) {
    if (parts[i] === "waypoints" && Number.isInteger(parts[i + 1])) { waypoint = parts[i + 1]; words.push(`waypoint ${waypoint + 1}`); i++; }
    else words.push(FIELD_NAMES[parts[i]] || String(parts[i]));
  }
  const field = parts.length ? parts[parts.length - 1] : null;
  return { text: words.join(": ") || "request", waypoint, field };
}
function say(el, text, bad) { el.textContent = text; el.classList.toggle("bad", !!bad); }

// ---------------------------------------------------------------- login
async function boot() {
  try {
    const me = await api("GET", "/api/auth/me");
    return loggedIn(me);
  } catch (e) { /* not logged in */ }
  const status = await api("GET", "/api/auth/status");
  $("login").hidden = false;
  $("setup-form").hidden = !status.needs_setup;
  $("login-form").hidden = status.needs_setup;
}
$("login-form").addEventListener("submit", async (ev) => {
  ev.preventDefault(); unlockAudio();
  try {
    const me = await api("POST", "/api/auth/login", { username: $("login-user").value, password: $("login-pass").value });
    if (S.signedOut) return location.reload(); // signed in again after a sign-out: start the page afresh
    loggedIn(me);
  } catch (e) { say($("login-error"), e.message, true); }
});
$("setup-form").addEventListener("submit", async (ev) => {
  ev.preventDefault(); unlockAudio();
  try {
    loggedIn(await api("POST", "/api/auth/setup", { token: $("setup-token").value.trim(), username: $("setup-user").value,
      password: $("setup-pass").value }));
  } catch (e) { say($("setup-error"), e.message, true); }
});
$("logout").addEventListener("click", async () => { try { await api("POST", "/api/auth/logout"); } finally { location.reload(); } });

async function loggedIn(me) {
  S.me = me; S.csrf = me.csrf_token;
  $("login").hidden = true; $("app").hidden = false;
  $("who-name").textContent = `${me.username} (${me.role})`;
  document.body.classList.add("signed-in"); // shows the stop and "Log out" (hidden before login)
  if (me.role === "viewer") watchOnly();
  document.dispatchEvent(new CustomEvent("shore:login", { detail: me })); // users.js: the Users tab for admins
  S.config = await api("GET", "/api/config");
  initMap(); initPlots(); connect(); refreshMissionList(); refreshLog();
}

// A viewer watches (web/auth.py): the controls the app would refuse them (403) are disabled and say why, so that
// a watch-only crew member never finds out at the moment a command matters. EMERGENCY STOP stays: anyone signed in
// may stop the boat.
const OPERATOR_ONLY = ["button[data-cmd]", "#mode-set", "#mode-select", "#mission-save", "#mission-upload",
  "#mission-import", "#clogs-fetch"];
function watchOnly() {
  document.body.classList.add("viewer");
  for (const el of document.querySelectorAll(OPERATOR_ONLY.join(","))) {
    el.disabled = true;
    el.title = "you are signed in as a viewer: an operator commands the boat and saves missions";
  }
  $("who-name").title = "viewer: watch only (EMERGENCY STOP works)";
}

// ---------------------------------------------------------------- emergency stop
// One press, one id, sent to both listeners at once: the app's, and the stop process's own (web/stop_process.py: a
// process of its own, so a busy or dead app cannot hold it up); each stops the boat for that press and answers with
// its attempt; the first answer is shown until the live view has the app's attempt of the same press. The status
// line belongs to one press: this page's until the next action (a refusal stays), or the boat's last stop from
// anywhere (who, its age). It gives way once the boat is ARMED again after that stop; a stop from before this page
// loaded, or older than STOP_CURRENT_S and not this page's, shows as past; it looks stale when its data is.
const STOP_CURRENT_S = 30;
function pressId() {
  const bytes = new Uint8Array(16); crypto.getRandomValues(bytes); // randomUUID needs a secure context; this does not
  return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}
async function emergencyStop() {
  const press = S.press = { id: pressId(), error: null, attempts: null };
  renderStop();
  const body = { press_id: press.id };
  try {
    const both = [api("POST", "/api/estop", body)];
    if (S.config && S.config.stop_port) {
      both.push(fetch(`${location.protocol}//${location.hostname}:${S.config.stop_port}/api/estop`, {
        method: "POST", credentials: "include", body: JSON.stringify(body),
        headers: { "X-CSRF-Token": S.csrf, "Content-Type": "application/json" } })
        .then((r) => (r.ok ? r.json() : Promise.reject(new Error(`stop listener: ${r.status}`)))));
    }
    const attempts = await Promise.any(both);
    const at = Date.now();
    press.attempts = attempts.map((a) => ({ ...a, seenAt: at }));
    if (!attempts.length) press.error = "no vehicle known to stop";
  } catch (e) { press.error = (e.errors || [e]).map((x) => x.message).join("; "); }
  renderStop();
}
$("estop").addEventListener("click", emergencyStop);
document.addEventListener("keydown", (ev) => {
  if (!S.me) return;
  const typing = ["INPUT", "TEXTAREA", "SELECT"].includes(document.activeElement && document.activeElement.tagName);
  if (ev.key === "Escape" || (ev.code === "Space" && !typing)) { ev.preventDefault(); emergencyStop(); }
});
function ago(s) { return s < 90 ? `${Math.max(0, s).toFixed(0)} s ago` : s < 5400 ? `${(s / 60).toFixed(0)} min ago` : `${(s / 3600).toFixed(1)} h ago`; }
function stopLine(v, press) {
  // the newest stop of this boat: the live view's (the app's attempt, kept current), or the answer to this page's
  // press when the live view does not have that press yet (the stop process may answer first: its own attempt)
  const answered = press && press.attempts ? press.attempts.find((a) => a.system_id === v.system_id) : null;
  const e = answered && (!v.estop || (v.estop.press_id !== answered.press_id && answered.requested_at >= v.estop.requested_at))
    ? answered : v.estop;
  if (!e) return null;
  if (e.rearmed_at !== null || (v.armed === true && e.disarm_confirmed === true)) return null; // armed again since
  const seenAt = e === v.estop ? S.lastFrameAt : e.seenAt; // when age_s was true, on this page's clock
  const age = e.age_s + (Date.now() - seenAt) / 1000;
  const mine = !!press && e.press_id === press.id; // attempt ids are per process: the press id is the one key
  const ack = e.acked ? `ACK ${e.ack_latency_ms.toFixed(0)} ms` : (e.done ? "NO ACK" : "sent…");
  const hb = e.disarm_confirmed === true ? `HEARTBEAT: DISARMED${e.confirm_latency_ms === null ? "" : ` (+${e.confirm_latency_ms.toFixed(0)} ms)`}`
    : e.disarm_confirmed === false ? "HEARTBEAT: STILL ARMED" : (e.done ? "HEARTBEAT: not seen" : "waiting for HEARTBEAT");
  const when = new Date(e.requested_at * 1000).toLocaleTimeString([], { hour12: false });
  const pressedBeforeThisPage = seenAt - e.age_s * 1000 < S.loadedAt;
  const past = !mine && (pressedBeforeThisPage || age > STOP_CURRENT_S);
  const text = `${past ? "last stop" : "STOP"} #${v.system_id} by ${e.username} at ${when} (${ago(age)})\n${ack} · ${hb}`;
  return { text, press: e.press_id, past, bad: !(e.acked && e.disarm_confirmed === true), stale: v.alarms.length > 0 };
}
function renderStop() {
  const el = $("estop-status"), press = S.press;
  let text = "", state = "", bad = false, stale = false, pressShown = "";
  if (press && press.error) [text, state, bad] = [`STOP FAILED: ${press.error}`, "failed", true]; // until the next action
  else if (press && !press.attempts) [text, state, bad] = ["STOP SENT…", "sent", true];
  else {
    const lines = Object.values(S.vehicles).map((v) => stopLine(v, press)).filter(Boolean);
    text = lines.map((l) => l.text).join("\n");
    state = !lines.length ? "" : lines.every((l) => l.past) ? "past" : "current";
    bad = lines.some((l) => l.bad && !l.past); stale = lines.some((l) => l.stale);
    pressShown = lines.length ? lines[0].press : "";
  }
  const quiet = S.lastFrameAt && Date.now() - S.lastFrameAt > 2000;
  if (text && state !== "failed" && state !== "sent" && (stale || quiet)) {
    text += quiet ? ` (stale: no data for ${((Date.now() - S.lastFrameAt) / 1000).toFixed(0)} s)` : " (stale: telemetry)";
    stale = true;
  }
  el.textContent = text; el.dataset.state = state; el.dataset.press = pressShown;
  el.classList.toggle("bad", bad); el.classList.toggle("past", state === "past"); el.classList.toggle("stale", stale);
}

// ---------------------------------------------------------------- live WebSocket
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/live`);
  S.ws = ws;
  ws.onopen = () => { S.wsBackoff = 500; };
  ws.onmessage = (ev) => onFrame(JSON.parse(ev.data));
  ws.onclose = (ev) => {
    if (ev.code === 4001) return signedOut(ev.reason); // the credential ended (web/api/live.py): no stale data left up
    setLink("DISCONNECTED from the shore app: reconnecting…", "bad");
    setTimeout(connect, S.wsBackoff); S.wsBackoff = Math.min(S.wsBackoff * 2, 5000);
  };
}
function signedOut(reason) {
  S.me = null; S.vehicles = {}; S.signedOut = true;
  $("app").hidden = true; document.body.classList.remove("signed-in");
  $("login").hidden = false; $("setup-form").hidden = true; $("login-form").hidden = false;
  say($("login-error"), `Signed out: ${reason || "the session ended"}. Log in again.`, true);
  setLink("signed out", "bad");
}
function setLink(text, cls) { const el = $("link-status"); el.textContent = text; el.className = `pill ${cls}`; }

function onFrame(f) {
  S.frames += 1; S.lastFrameAt = Date.now();
  if (f.type === "hello") {
    S.columns = f.columns; S.history = {};
    for (const [sid, rows] of Object.entries(f.history)) S.history[sid] = rows;
  } else {
    for (const [sid, row] of Object.entries(f.rows || {})) {
      const h = S.history[sid] || (S.history[sid] = []);
      h.push(row);
      const keep = (S.config.history_s || 300) * 5 + 10;
      if (h.length > keep) h.splice(0, h.length - keep);
    }
  }
  S.vehicles = {};
  for (const v of f.vehicles) S.vehicles[v.system_id] = v;
  if (S.selected === null || !S.vehicles[S.selected]) S.selected = f.vehicles.length ? f.vehicles[0].system_id : null;
  setLink(`live ${f.stream_hz} Hz`, "ok");
  if (f.log_revision !== S.logRevision) { S.logRevision = f.log_revision; refreshLog(); }
  render(); S.plotDirty = true;
}
setInterval(() => { // the shore app itself went quiet: that is an alarm too
  if (S.me && S.lastFrameAt && Date.now() - S.lastFrameAt > 2000) setLink("NO DATA from the shore app", "bad");
  renderAlarm(); renderStop(); renderFence(); // ages tick, and a status with no data behind it turns stale
}, 500);

// ---------------------------------------------------------------- rendering
function fmt(x, digits, unit) { return x === null || x === undefined ? "—" : `${Number(x).toFixed(digits)}${unit || ""}`; }
// The companion's values come at 4 Hz while it steers: one older than this is marked stale where it is shown.
const COMPANION_STALE_S = 2;
const staleNote = (entry) => (entry && entry.age_s > COMPANION_STALE_S ? ` <span class="bad stale-value">(stale, ${entry.age_s.toFixed(0)} s old)</span>` : "");
// A cross-track error with its 1-sigma: "0.42 ± 0.10 m" (no sd: "0.42 m"; no value: "—").
function withSd(x, sd) { return x === null || x === undefined ? "—" : `${Number(x).toFixed(2)}${sd === null || sd === undefined ? "" : ` ± ${Number(sd).toFixed(2)}`} m`; }
// The companion's cross-track error: its estimate's, with the estimate's 1-sigma (xte_m, xte_sd_m; the shore app
// refuses an xte_sd_m that is no standard deviation and says why), stale when they stopped coming.
function xteText(c) {
  const x = c.values.xte_m, sd = c.values.xte_sd_m, refused = (c.value_errors || {}).xte_sd_m;
  if (!x) return "—";
  const why = refused ? ` <span class="bad">(± refused: ${escapeHtml(refused)})</span>` : "";
  return `${withSd(x.value, sd ? sd.value : null)}${why}${staleNote(x)}`;
}
// The companion's station hold (hold_m: distance to the point, hold_s: seconds left, -1 until continued; both -1
// while not holding), marked stale when its values stopped coming.
function holdText(c) {
  const d = c.values.hold_m, left = c.values.hold_s;
  if (!d || d.value < 0) return "";
  const stale = staleNote(d);
  const rest = left && left.value >= 0 ? `${left.value.toFixed(0)} s left` : "until continued";
  return `<br><b class="hold" data-field="hold">HOLDING STATION</b> · ${d.value.toFixed(1)} m from the point · ${rest}${stale}`;
}

function render() {
  const chips = $("vehicles"); chips.innerHTML = "";
  for (const v of Object.values(S.vehicles)) {
    const b = document.createElement("button");
    b.className = `vchip${v.system_id === S.selected ? " sel" : ""}${v.alarms.length ? " lost" : ""}`;
    b.textContent = `Boat ${v.system_id} · ${(v.link && v.link.state) || "?"}`;
    b.onclick = () => { S.selected = v.system_id; render(); };
    chips.appendChild(b);
  }
  renderStop();
  lockForReplay();
  if (S.replay) { renderReplay(S.replay); updateMapVehicles(); return; } // never the live boat's values meanwhile
  const v = S.vehicles[S.selected];
  showMode(v);
  const t = $("telemetry");
  if (!v) { t.innerHTML = "<div class='k'>vehicles</div><div class='v bad'>none heard yet</div>"; updateMapVehicles(); return; }
  const c = v.companion;
  const val = (n) => (c.values[n] ? c.values[n].value : null);
  const rows = [
    ["mode", v.mode || "—"], ["armed", v.armed === null ? "—" : v.armed ? "ARMED" : "disarmed"],
    ["link", `${v.link.state || "—"} · ${fmt(v.heartbeat_age_s, 1, " s")}`],
    ["link quality", linkText(v.link)],
    ["MAVLink", v.signed ? "<span class='pill ok'>signed</span>" : "<span class='pill bad'>UNSIGNED</span>"], ["position", v.lat_deg === null ? "—" : `${v.lat_deg.toFixed(6)}, ${v.lon_deg.toFixed(6)}`],
    ["heading", fmt(v.heading_deg, 0, "°")], ["speed", fmt(v.speed_m_s, 2, " m/s")],
    ...targetRows(v),
    c.engaged ? ["cross-track (MPC)", xteText(c)] : ["cross-track", fmt(v.cross_track_error_m, 2, " m")],
    ["rudder", fmt(v.rudder_pct, 0, " %")], ["disturbance", fmt(val("yaw_dist"), 3, "")],
    ["battery", fmt(v.battery_voltage_v, 1, " V")], ["GPS", `${v.gps_fix || "—"} ${v.satellites ?? ""}`],
    ["fence", fenceBadge(v)],
  ];
  t.innerHTML = rows.map(([k, x]) => `<div class="k">${k}</div><div class="v${(k === "armed" && v.armed) || (k === "link" && v.link.state === "lost") || (k === "link quality" && linkPoor(v)) ? " bad" : ""}" data-field="${k}">${x}</div>`).join("");
  $("companion").innerHTML = c.present
    ? `<b>MPC companion:</b> ${c.engaged ? "<b>ENGAGED</b>" : "standby"} (${c.backend || "?"}) · <span data-field="xte">XTE ${xteText(c)}</span> · cmd ${fmt(val("cmd_d"), 1, "")}${c.engaged ? holdText(c) : ""}${c.last_text ? `<br>${escapeHtml(c.last_text)}` : ""}`
    : `<b>MPC companion:</b> <span class="error">absent</span> (no HEARTBEAT from component 191)${c.last_text ? `<br>${escapeHtml(c.last_text)}` : ""}`;
  $("companion-texts").innerHTML = (c.texts || []).slice(-4).map((x) => `${new Date(x.at * 1000).toLocaleTimeString()} ${escapeHtml(x.text)}`).join("<br>");
  renderHeld(v);
  renderMessages();
  renderGap(v);
  const up = v.upload;
  if (up) {
    $("upload-bar").style.width = `${up.total ? (100 * up.sent) / up.total : 0}%`;
    $("upload-text").textContent = up.state === "running" ? `uploading ${up.sent}/${up.total}` : up.state === "done" ? `uploaded ${up.total} items, verified` : `upload failed: ${up.error}`;
    const job = S.uploadJob;
    if (job && job.id === up.id && job.sid === v.system_id && up.state !== "running") {
      S.uploadJob = null;
      if (up.state === "done") say($("mission-answer"), `upload verified: boat ${v.system_id} holds mission ${up.mission_id} v${up.version} (${up.total} items; ${job.figures})`);
      else say($("mission-answer"), `upload FAILED: ${up.error}`, true);
    }
  }
  updateMapVehicles();
}
// A .tlog replaying (web/static/logs.js sets S.replay: the row and grid words at the replay's time): the grid and the
// companion's box show the log, under a REPLAY banner with the log's time; what a log does not hold (the link's
// figures, the mission on the boat) says so instead of showing the live boat's. The header (alarms, stop) stays live.
function renderReplay(r) {
  const x = r.values || {}, st = r.state || {};
  const when = `${new Date(r.t * 1000).toISOString().replace("T", " ").slice(0, 19)} UTC`;
  $("vehicle-replay").hidden = false;
  $("vehicle-replay-text").textContent = `REPLAY of ${r.id} at ${when}: not the live boat`;
  const notInLog = "— (replay: not in the log)";
  const rows = [
    ["REPLAY", escapeHtml(when)], ["mode", escapeHtml(st.mode || "—")],
    ["armed", st.armed === null || st.armed === undefined ? "—" : st.armed ? "ARMED" : "disarmed"],
    ["link", notInLog], ["position", x.lat === null || x.lat === undefined ? "—" : `${x.lat.toFixed(6)}, ${x.lon.toFixed(6)}`],
    ["heading", fmt(x.heading_deg, 0, "°")], ["speed", fmt(x.speed_m_s, 2, " m/s")],
    st.companion_engaged ? ["cross-track (MPC)", withSd(x.xte_companion_m, x.xte_sd_m)] : ["cross-track", fmt(x.xte_fc_m, 2, " m")],
    ["rudder", fmt(x.rudder_pct, 0, " %")], ["disturbance", fmt(x.yaw_dist, 3, "")],
    ["battery", fmt(x.battery_v, 1, " V")], ["GPS", `${escapeHtml(st.gps_fix || "—")} ${x.satellites ?? ""}`],
  ];
  $("telemetry").innerHTML = rows.map(([k, val]) => `<div class="k replay">${k}</div><div class="v replay${k === "armed" && st.armed ? " bad" : ""}" data-field="${k}">${val}</div>`).join("");
  $("companion").innerHTML = `<b>MPC companion (replay):</b> ${!st.companion_present ? "<span class='error'>absent</span>"
    : `${st.companion_engaged ? "<b>ENGAGED</b>" : "standby"} (${escapeHtml(st.companion_backend || "?")})`} · <span data-field="xte">XTE ${withSd(x.xte_companion_m, x.xte_sd_m)}</span> · cmd ${fmt(x.companion_cmd, 1, "")}`;
  $("companion-texts").innerHTML = r.messages.filter((m) => m.component === 191).slice(-4)
    .map((m) => `${new Date(m.t * 1000).toLocaleTimeString()} ${escapeHtml(m.text)}`).join("<br>");
  $("held-mission").textContent = "mission on the boat: not shown during a replay";
  $("link-gap").hidden = true;
  renderMessages();
}
// no command goes to the live boat from a page showing a replay (EMERGENCY STOP still does): Back to live first
function lockForReplay() {
  const on = !!S.replay;
  if (!!S.replayLocked === on) return;
  S.replayLocked = on;
  if (!on) $("vehicle-replay").hidden = true;
  const viewer = document.body.classList.contains("viewer");
  for (const el of document.querySelectorAll("button[data-cmd], #mode-set, #mode-select")) {
    if (viewer) continue; // watchOnly's refusal stays
    el.disabled = on;
    if (on) { el.dataset.liveTitle = el.title; el.title = "a replay is shown: Back to live to command the boat"; }
    else { el.title = el.dataset.liveTitle || ""; delete el.dataset.liveTitle; }
  }
}
// the boat's geofence as one state (gcs.fence_status): disabled / inside / BREACHED, with its breaches so far; stale
// (greyed, "stale") when the message it comes from is old or the shore app itself went quiet
const FENCE_WORDS = { unknown: "not reported", none: "no fence", disabled: "disabled", inside: "inside", breached: "BREACHED" };
function fenceBadge(v) {
  const f = v.fence, quiet = S.lastFrameAt && Date.now() - S.lastFrameAt > 2000;
  const stale = f.state !== "unknown" && (f.stale || quiet);
  const cls = f.state === "breached" ? "bad" : f.state === "inside" ? "ok" : "off";
  const count = f.breach_count ? ` · ${f.breach_count} breach${f.breach_count === 1 ? "" : "es"}` : "";
  const old = !stale ? "" : quiet ? " (stale: no data from the shore app)" : ` (stale: ${fmt(f.age_s, 0, " s")} old)`;
  // disarmed outside: no alarm (web/fleet.py), Rover refuses to arm there
  const word = f.state === "breached" && v.armed === false ? "OUTSIDE: arming refused" : FENCE_WORDS[f.state];
  return `<span id="fence-badge" class="pill ${cls}${stale ? " stale" : ""}" data-state="${f.state}" data-stale="${stale}">${word}</span>${count}${old}`;
}
function renderFence() { // between frames too: a shore app gone quiet turns the badge stale
  const v = S.vehicles[S.selected], cell = document.querySelector('#telemetry [data-field="fence"]');
  if (v && cell) cell.innerHTML = fenceBadge(v);
}
// the selected boat's newest STATUSTEXTs; while a .tlog replays (web/static/logs.js sets S.replay), the replay's up to
// its time, with their times, under a REPLAY heading
function renderMessages() {
  const r = S.replay, v = S.vehicles[S.selected];
  const list = r ? r.messages : (v && v.messages) || [];
  const at = (m) => (m.t === undefined ? "" : `${new Date(m.t * 1000).toLocaleTimeString()} `);
  $("messages").innerHTML = (r ? `<b>REPLAY of ${escapeHtml(r.id)}:</b><br>` : "") +
    list.slice(-5).map((m) => `${at(m)}${m.severity}: ${escapeHtml(m.text)}`).join("<br>");
}
// the link's figures (web.link_view): loss from sequence numbers, TIMESYNC round trip, the SiK radio's status
function linkText(l) {
  const radio = l.rssi === null ? (l.radio_age_s === null ? "no radio status" : `radio status ${fmt(l.radio_age_s, 0, " s")} old`)
    : `rssi ${l.rssi}/${l.remrssi} · fade ${fmt(l.fade_margin_db, 0, "")}/${fmt(l.remote_fade_margin_db, 0, " dB")} · txbuf ${l.txbuf} %`;
  return `loss ${fmt(l.loss_percent, 0, " %")} · rtt ${fmt(l.latency_ms, 0, " ms")} · ${radio}`;
}
// the last time the link was lost (web.link_gap): what got through meanwhile, and where Resume goes on from
function renderGap(v) {
  const el = $("link-gap"), g = v.link.gap;
  el.hidden = !g;
  if (!g) return;
  const when = (t) => new Date(t * 1000).toLocaleTimeString();
  const facts = (f) => `${f.mode || "?"}${f.armed ? " armed" : ""}, item ${f.mission_seq ?? "?"}`;
  const head = g.open ? `<b class="error">LINK DOWN since ${when(g.started_at)} (${fmt(g.duration_s, 0, " s")})</b>`
    : `<b>Link was down ${fmt(g.duration_s, 0, " s")}</b> (${when(g.started_at)} to ${when(g.ended_at)})`;
  const what = `before: ${facts(g.before)}${g.open ? "" : ` · after: ${facts(g.after)}`}`;
  const resume = !g.open && v.mode === "HOLD" && g.resume_item ? `<br><b>Resume</b> continues the mission from item ${g.resume_item}.` : "";
  const texts = g.texts.map((x) => `${when(x.at)} ${x.severity}: ${escapeHtml(x.text)}`).join("<br>");
  const items = g.mission_current.map((x) => `${when(x.at)} item ${x.seq}`).join(", ");
  el.innerHTML = `${head}<br>${what}${resume}<br>${texts || "no text from the boat got through"}${items ? `<br>MISSION_CURRENT: ${items}` : ""}`;
}
const linkPoor = (v) => v.alarms.some((a) => /^(LINK POOR|RADIO|LINK SLOW)/.test(a));
function showMode(v) { // the selector shows the boat's mode; a choice being made is left alone until the mode changes
  const sel = $("mode-select");
  const mode = v && v.mode;
  if (!mode || (sel.dataset.shown === mode && sel.value !== "") || document.activeElement === sel) return;
  if (![...sel.options].some((o) => o.value === mode)) sel.append(new Option(mode, mode));
  sel.value = mode; sel.dataset.shown = mode;
}
function escapeHtml(s) { return String(s).replace(/[&<>"]/g, (ch) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[ch]); }
function renderAlarm() {
  const alarms = [];
  for (const v of Object.values(S.vehicles)) for (const a of v.alarms) alarms.push(`Boat ${v.system_id}: ${a}`);
  if (S.me && S.lastFrameAt && Date.now() - S.lastFrameAt > 2000) alarms.push("NO DATA from the shore app");
  const el = $("alarm");
  el.hidden = !alarms.length; el.textContent = alarms.join(" · ");
  S.alarmOn = alarms.length > 0;
}

// ---------------------------------------------------------------- alarm sound
function unlockAudio() {
  if (S.audio) return;
  try { S.audio = new (window.AudioContext || window.webkitAudioContext)(); } catch (e) { S.audio = null; }
}
setInterval(() => {
  if (!S.alarmOn || !S.audio) return;
  const o = S.audio.createOscillator(), g = S.audio.createGain();
  o.type = "square"; o.frequency.value = 880; g.gain.value = 0.6;
  o.connect(g); g.connect(S.audio.destination); o.start(); o.stop(S.audio.currentTime + 0.25);
}, 700);

// ---------------------------------------------------------------- commands
async function sendCommand(cmd, body) {
  const el = $("cmd-answer");
  if (S.selected === null) return say(el, "no vehicle selected", true);
  if (S.press && S.press.error) { S.press = null; renderStop(); } // a refused stop stays until the next action
  say(el, `${cmd}: sent…`);
  try {
    const a = await api("POST", `/api/vehicles/${S.selected}/commands/${cmd}`, body);
    say(el, `${a.command}: ${a.answer} (${a.latency_ms.toFixed(0)} ms)`);
  } catch (e) { say(el, `${cmd}: ${e.message}`, true); }
}
for (const b of document.querySelectorAll("button[data-cmd]")) b.addEventListener("click", () => sendCommand(b.dataset.cmd));
$("mode-set").addEventListener("click", async () => {
  await sendCommand("set_mode", { mode: $("mode-select").value });
  delete $("mode-select").dataset.shown; // whatever the answer: show the boat's mode again
});
for (const tab of document.querySelectorAll(".tab")) {
  tab.addEventListener("click", () => {
    for (const t of document.querySelectorAll(".tab")) t.classList.toggle("active", t === tab);
    for (const p of document.querySelectorAll(".tabpane")) p.hidden = p.id !== `tab-${tab.dataset.tab}`;
  });
}
async function refreshLog() {
  if (!S.me) return;
  try {
    const rows = await api("GET", "/api/commands?limit=50");
    $("log-table").querySelector("tbody").innerHTML = rows.map((r) => `<tr><td>${r.at.replace("T", " ").slice(0, 19)}</td><td>${escapeHtml(r.username)}</td><td>${r.system_id}</td><td>${escapeHtml(r.command)} ${escapeHtml(r.detail)}</td><td class="${r.ok === true ? "ok" : r.ok === false ? "bad" : ""}">${escapeHtml(r.answer)}</td></tr>`).join("");
  } catch (e) { /* shown on the next frame */ }
}

// ---------------------------------------------------------------- map
const M_PER_DEG = 111320;
function initMap() {
  const map = L.map("map", { zoomControl: true, attributionControl: false, maxZoom: 22 }).setView([0, 0], 3);
  S.map = map;
  if (S.config.tile_url) L.tileLayer(S.config.tile_url, { maxZoom: 22, maxNativeZoom: 19 }).addTo(map);
  L.control.scale({ metric: true, imperial: false, maxWidth: 200 }).addTo(map);
  const North = L.Control.extend({ onAdd() { const d = L.DomUtil.create("div", "north"); d.innerHTML = "N ↑"; d.title = "north is up"; return d; } });
  new North({ position: "topright" }).addTo(map);
  S.gridLayer = L.layerGroup().addTo(map);
  S.track = L.polyline([], { color: "#e00000", weight: 3 }).addTo(map);
  S.wpLayer = L.layerGroup().addTo(map);
  S.fenceLayer = L.layerGroup().addTo(map);
  map.on("moveend zoomend", drawGrid);
  map.on("click", (ev) => {
    if (S.measure && S.measure.active) return; // measuring: clicks measure (web/static/measure.js)
    if (S.survey && S.survey.drawing) return; // drawing a survey area: clicks are its corners (web/static/survey.js)
    if (S.fenceTool && S.fenceTool.drawing) return; // drawing the fence (web/static/fence_tool.js)
    if (!S.addMode) return hint("toggle + Add waypoints to add points");
    S.mission.waypoints.push({ lat: ev.latlng.lat, lon: ev.latlng.lng, speed_m_s: null });
    missionChanged(true);
  });
  map.on("dragstart", () => { S.follow = false; $("follow").setAttribute("aria-pressed", "false"); });
  import("/static/measure.js").then((m) => m.installMeasure(S));
  import("/static/waypoint_coords.js").then((m) => m.installWaypointCoords(S, missionChanged));
  import("/static/fence_tool.js").then((m) => m.installFence(S, missionChanged));
}
$("add-mode").addEventListener("click", () => { S.addMode = !S.addMode; $("add-mode").setAttribute("aria-pressed", String(S.addMode)); if (S.addMode) $("map-hint").hidden = true; });
function hint(text) {
  const el = $("map-hint"); el.textContent = text; el.hidden = false;
  clearTimeout(S.hintTimer); S.hintTimer = setTimeout(() => { el.hidden = true; }, 4000);
}
$("follow").addEventListener("click", () => { S.follow = !S.follow; $("follow").setAttribute("aria-pressed", String(S.follow)); });

function drawGrid() {
  const map = S.map; if (!map || !S.gridOrigin) return;
  S.gridLayer.clearLayers();
  const b = map.getBounds(), o = S.gridOrigin, cos = Math.cos((o[0] * Math.PI) / 180);
  const widthM = (b.getEast() - b.getWest()) * M_PER_DEG * cos;
  const steps = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, 20000, 50000];
  const step = steps.find((s) => widthM / s <= 10) || 100000;
  const n0 = Math.floor(((b.getSouth() - o[0]) * M_PER_DEG) / step), n1 = Math.ceil(((b.getNorth() - o[0]) * M_PER_DEG) / step);
  const e0 = Math.floor(((b.getWest() - o[1]) * M_PER_DEG * cos) / step), e1 = Math.ceil(((b.getEast() - o[1]) * M_PER_DEG * cos) / step);
  if ((n1 - n0) * (e1 - e0) > 2000) return;
  const style = { color: "#3a6b8c", weight: 1, opacity: 0.7, interactive: false };
  for (let i = n0; i <= n1; i++) {
    const lat = o[0] + (i * step) / M_PER_DEG;
    S.gridLayer.addLayer(L.polyline([[lat, b.getWest()], [lat, b.getEast()]], { ...style, weight: i === 0 ? 2 : 1 }));
    S.gridLayer.addLayer(L.marker([lat, b.getWest()], { interactive: false, icon: L.divIcon({ className: "grid-label", html: `${i * step} m N`, iconSize: [80, 14], iconAnchor: [-4, 14] }) }));
  }
  for (let j = e0; j <= e1; j++) {
    const lon = o[1] + (j * step) / (M_PER_DEG * cos);
    S.gridLayer.addLayer(L.polyline([[b.getSouth(), lon], [b.getNorth(), lon]], { ...style, weight: j === 0 ? 2 : 1 }));
    S.gridLayer.addLayer(L.marker([b.getSouth(), lon], { interactive: false, icon: L.divIcon({ className: "grid-label", html: `${j * step} m E`, iconSize: [80, 14], iconAnchor: [-2, 16] }) }));
  }
}
function setOrigin(lat, lon, zoom) {
  if (S.gridOrigin) return;
  S.gridOrigin = [lat, lon];
  S.map.setView([lat, lon], zoom || 17);
  drawGrid();
}

function updateMapVehicles() { // during a replay the live boats are off the map (the replay's marker and track are on)
  if (!S.map) return;
  for (const v of Object.values(S.vehicles)) {
    if (v.lat_deg === null) continue;
    setOrigin(v.lat_deg, v.lon_deg, 17);
    let m = S.boatMarkers[v.system_id];
    if (S.replay) { if (m) m.remove(); continue; }
    if (m && !S.map.hasLayer(m)) m.addTo(S.map);
    const html = `<div style="transform: rotate(${(v.heading_deg || 0) - 90}deg)">➤</div>`;
    if (!m) {
      m = S.boatMarkers[v.system_id] = L.marker([v.lat_deg, v.lon_deg], { interactive: false, zIndexOffset: 1000,
        icon: L.divIcon({ className: "boat-icon", html, iconSize: [34, 34], iconAnchor: [17, 17] }) }).addTo(S.map);
    } else {
      m.setLatLng([v.lat_deg, v.lon_deg]);
      m.getElement() && (m.getElement().innerHTML = html);
    }
    if (S.follow && v.system_id === S.selected && !S.map.getBounds().pad(-0.2).contains([v.lat_deg, v.lon_deg])) S.map.panTo([v.lat_deg, v.lon_deg]);
  }
  const h = S.replay ? [] : S.history[S.selected] || [];
  S.track.setLatLngs(h.filter((r) => r[1] !== null).map((r) => [r[1], r[2]]));
}

// ---------------------------------------------------------------- the mission the boat holds ("on the boat")
const NAV_WAYPOINT = 16;
function distM(a, b) { // short-range metres (the target is near the boat); the server checks long ranges
  const cos = Math.cos((a[0] * Math.PI) / 180);
  return Math.hypot((b[0] - a[0]) * M_PER_DEG, (b[1] - a[1]) * M_PER_DEG * cos);
}
async function fetchHeld(sid, revision) {
  if (S.heldFetching[sid] === revision) return;
  S.heldFetching[sid] = revision;
  try { S.held[sid] = await api("GET", `/api/vehicles/${sid}/mission/held`); } catch (e) { S.heldFetching[sid] = null; return; }
  if (sid === S.selected) { drawHeld(); render(); }
}
function renderHeld(v) {
  const mh = v.mission_held;
  const held = S.held[v.system_id];
  if (mh && (!held || held.revision !== mh.revision)) fetchHeld(v.system_id, mh.revision);
  const el = $("held-mission");
  if (!mh || !held) { el.textContent = "mission on the boat: not read yet"; return; }
  const wps = held.document ? held.document.waypoints.length : 0;
  const when = held.read_at ? `read ${new Date(held.read_at * 1000).toLocaleTimeString()} (${held.why})` : "never read";
  const checks = held.checks ? ` · ${fmt(held.checks.total_length_m, 0, " m")} long` : "";
  const n = (k, word) => `${k} ${word}${k === 1 ? "" : "s"}`;
  const fence = held.fence_shapes === null ? "fence not read" : `fence: ${held.fence_shapes ? n(held.fence_shapes, "shape") : "none"} · ${n(held.rally_points, "rally point")}`;
  el.innerHTML = `<b>Mission on the boat:</b> ${held.items === null ? "unknown" : `${wps} waypoints${checks}`} · <span id="held-fence">${fence}</span> · ${escapeHtml(when)}`
    + (held.error ? `<br><span class="error">last read failed: ${escapeHtml(held.error)}</span>` : "")
    + (held.fence_error ? `<br><span class="error">fence and rally points not read: ${escapeHtml(held.fence_error)}</span>` : "");
  if (S.heldLayer && S.heldLayer._sid !== S.selected) drawHeld();
}
function targetRows(v) {
  const held = S.held[v.system_id];
  const items = held && held.items ? held.items : [];
  const navs = items.filter((i) => i.seq >= 1 && i.command === NAV_WAYPOINT);
  const target = items.find((i) => i.seq === v.mission_seq && i.seq >= 1 && i.command === NAV_WAYPOINT);
  const home = held && held.document && held.document.home;
  const rows = [["home", home ? `${home.lat.toFixed(6)}, ${home.lon.toFixed(6)}` : "—"]];
  if (!target || v.lat_deg === null) {
    rows.push(["target", v.mission_seq === null ? "—" : `item ${v.mission_seq}`], ["progress", navs.length ? `— of ${navs.length} waypoints` : "no mission"]);
    return rows;
  }
  const number = navs.indexOf(target) + 1;
  const d = distM([v.lat_deg, v.lon_deg], [target.x, target.y]);
  const eta = v.speed_m_s > 0.2 ? d / v.speed_m_s : null;
  rows.push(["target", `waypoint ${number} (item ${target.seq})`], ["to target", `${fmt(d, 0, " m")} · ${eta === null ? "—" : `${Math.round(eta)} s`}`],
    ["progress", `waypoint ${number} of ${navs.length}`]);
  return rows;
}
function drawHeld() {
  if (!S.map) return;
  if (S.heldLayer) S.map.removeLayer(S.heldLayer);
  const held = S.held[S.selected];
  S.heldLayer = L.layerGroup().addTo(S.map); S.heldLayer._sid = S.selected;
  if (!held || !held.document) return;
  const wps = held.document.waypoints;
  // on the boat: solid blue under the editor's dashed black line
  S.heldLayer.addLayer(L.polyline(wps.map((w) => [w.lat, w.lon]), { color: "#0044cc", weight: 6, opacity: 0.8, interactive: false }));
  wps.forEach((w, i) => S.heldLayer.addLayer(L.circleMarker([w.lat, w.lon], { radius: 6, color: "#0044cc", fillColor: "#fff", fillOpacity: 1, weight: 3, interactive: false })
    .bindTooltip(`on the boat: ${i + 1}`, { permanent: false })));
  if (held.document.home) {
    const h = held.document.home;
    S.heldLayer.addLayer(L.marker([h.lat, h.lon], { interactive: false, icon: L.divIcon({ className: "home-icon", html: "H", iconSize: [26, 26], iconAnchor: [13, 13] }) }));
  }
  // the boat's own fence and rally points (read with its mission): dotted, under the editor's solid ones
  const f = held.document.fence, style = (inc) => ({ color: inc ? "#008a2e" : "#c00000", weight: 5, dashArray: "2 9", fill: false, interactive: false,
    className: `held-fence-${inc ? "in" : "out"}` });
  for (const p of f.polygons) S.heldLayer.addLayer(L.polygon(p.polygon.map((v) => [v.lat, v.lon]), style(p.inclusion)).bindTooltip("fence on the boat"));
  for (const c of f.circles) S.heldLayer.addLayer(L.circle([c.center.lat, c.center.lon], { radius: c.radius_m, ...style(c.inclusion) }));
  held.document.rally.forEach((r, i) => S.heldLayer.addLayer(L.marker([r.lat, r.lon], { interactive: false, title: `rally point ${i + 1} on the boat`,
    icon: L.divIcon({ className: "rally-icon held-rally", html: "R", iconSize: [24, 24], iconAnchor: [12, 12] }) })));
  if (wps.length) setOrigin(wps[0].lat, wps[0].lon, 17);
}
$("held-to-editor").addEventListener("click", () => {
  const held = S.held[S.selected];
  if (!held || !held.document) return say($("mission-answer"), "no mission read from the boat yet", true);
  S.mission = newMission(held.document, { name: `from boat ${S.selected}` });
  $("mission-name").value = S.mission.name; missionChanged(true); panToMission();
});

// ---------------------------------------------------------------- mission editor (map + table)
function panToMission() { // an imported or loaded mission may be far from where the map looks: show it
  const pts = S.mission.waypoints.map((w) => [w.lat, w.lon]);
  if (!S.map || !pts.length) return;
  S.follow = false; $("follow").setAttribute("aria-pressed", "false");
  if (pts.length === 1) S.map.setView(pts[0], Math.max(S.map.getZoom(), 16));
  else S.map.fitBounds(L.latLngBounds(pts).pad(0.15));
}
function missionChanged(rebuildLine) {
  const wps = S.mission.waypoints;
  if (wps.length) setOrigin(wps[0].lat, wps[0].lon, 17);
  if (rebuildLine) {
    if (S.line) S.map.removeLayer(S.line);
    S.line = L.polyline(wps.map((w) => [w.lat, w.lon]), { color: "#000", weight: 4, dashArray: "8 6" }).addTo(S.map);
    if (wps.length >= 2 && S.line.pm) {
      S.line.pm.enable({ allowSelfIntersection: true, draggable: false, removeVertexOn: "contextmenu" });
      S.line.on("pm:markerdragend", (e) => { const i = e.indexPath[0]; const ll = S.line.getLatLngs()[i]; Object.assign(wps[i], { lat: ll.lat, lon: ll.lng }); missionChanged(false); });
      S.line.on("pm:vertexadded", (e) => { wps.splice(e.indexPath[0], 0, { lat: e.latlng.lat, lon: e.latlng.lng, speed_m_s: null }); missionChanged(false); });
      S.line.on("pm:vertexremoved", (e) => { wps.splice(e.indexPath[0], 1); missionChanged(false); });
    }
  }
  drawFence();
  S.wpLayer.clearLayers();
  wps.forEach((w, i) => S.wpLayer.addLayer(L.marker([w.lat, w.lon], { interactive: false,
    icon: L.divIcon({ className: "wp-icon", html: `${i + 1}`, iconSize: [30, 30], iconAnchor: [15, 15] }) })));
  const body = $("wp-table").querySelector("tbody");
  body.innerHTML = "";
  wps.forEach((w, i) => {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td>${i + 1}</td><td><button class="coord small" data-index="${i}" title="type the coordinates" aria-label="coordinates of waypoint ${i + 1}">${w.lat.toFixed(6)}, ${w.lon.toFixed(6)}</button></td><td><input type="number" min="0.1" max="50" step="0.1" value="${w.speed_m_s ?? ""}" aria-label="speed of leg ${i + 1}"></td><td><button class="small wp-delete" aria-label="delete waypoint ${i + 1}">Delete</button></td>`;
    tr.querySelector("input").addEventListener("change", (ev) => { const x = ev.target.value; w.speed_m_s = x === "" ? null : Number(x); });
    tr.querySelector("button.wp-delete").addEventListener("click", () => { wps.splice(i, 1); missionChanged(true); });
    body.appendChild(tr);
  });
  $("mission-meta").textContent = S.mission.id ? `mission ${S.mission.id}, version ${S.mission.version} · ${wps.length} waypoints` : `new mission · ${wps.length} waypoints (not saved)`;
}
function drawFence() { // the mission's own geofence (green: stay inside, red: stay out) and rally points (R)
  S.fenceLayer.clearLayers();
  const style = (inc) => ({ color: inc ? "#008a2e" : "#c00000", weight: 3, fillOpacity: inc ? 0.04 : 0.2, interactive: false });
  for (const p of S.mission.fence.polygons) S.fenceLayer.addLayer(L.polygon(p.polygon.map((v) => [v.lat, v.lon]), { ...style(p.inclusion), className: `fence-${p.inclusion ? "in" : "out"}` }));
  for (const c of S.mission.fence.circles) S.fenceLayer.addLayer(L.circle([c.center.lat, c.center.lon], { radius: c.radius_m, ...style(c.inclusion), className: `fence-${c.inclusion ? "in" : "out"}` }));
  S.mission.rally.forEach((r, i) => S.fenceLayer.addLayer(L.marker([r.lat, r.lon], { interactive: false, title: `rally point ${i + 1}`,
    icon: L.divIcon({ className: "rally-icon", html: "R", iconSize: [24, 24], iconAnchor: [12, 12] }) })));
  const f = S.mission.fence, n = f.polygons.length + f.circles.length;
  $("fence-meta").textContent = n || S.mission.rally.length ? `fence: ${f.polygons.length} polygons, ${f.circles.length} circles · ${S.mission.rally.length} rally points` : "no fence";
}
function markInvalid(fields) { // the waypoints (and their speed fields) a refusal named
  const rows = $("wp-table").querySelectorAll("tbody tr");
  rows.forEach((tr) => { tr.classList.remove("invalid"); tr.querySelectorAll(".invalid").forEach((x) => x.classList.remove("invalid")); });
  for (const f of fields || []) {
    const tr = f.waypoint === null ? null : rows[f.waypoint];
    if (!tr) continue;
    tr.classList.add("invalid");
    const cellOf = { speed_m_s: "input", lat: "td:nth-child(2)", lon: "td:nth-child(2)" }[f.field];
    const target = cellOf && tr.querySelector(cellOf);
    if (target) { target.classList.add("invalid"); if (target.tagName === "INPUT") target.focus(); }
  }
}
function loadMission(m) {
  S.mission = newMission(m.document, { id: m.id, version: m.version, name: m.name });
  $("mission-name").value = m.name;
  missionChanged(true); panToMission();
}
async function refreshMissionList(selectId) {
  const list = await api("GET", "/api/missions");
  const sel = $("mission-list");
  sel.innerHTML = `<option value="">— saved missions (${list.length}) —</option>` + list.map((m) => `<option value="${m.id}">${escapeHtml(m.name)} (v${m.version}, ${m.waypoints} wp)</option>`).join("");
  if (selectId) sel.value = String(selectId);
}
$("mission-list").addEventListener("change", async (ev) => {
  if (!ev.target.value) return;
  try { loadMission(await api("GET", `/api/missions/${ev.target.value}`)); say($("mission-answer"), ""); } catch (e) { say($("mission-answer"), e.message, true); }
});
$("mission-new").addEventListener("click", () => { S.mission = newMission(); $("mission-name").value = ""; $("mission-list").value = ""; missionChanged(true); });
$("mission-save").addEventListener("click", async () => {
  const el = $("mission-answer");
  const body = { name: $("mission-name").value.trim() || "unnamed", document: { home: S.mission.home, waypoints: S.mission.waypoints, fence: S.mission.fence, rally: S.mission.rally } };
  try {
    const m = S.mission.id ? await api("PUT", `/api/missions/${S.mission.id}?base_version=${S.mission.version}`, body) : await api("POST", "/api/missions", body);
    loadMission(m); await refreshMissionList(m.id);
    say(el, `saved: mission ${m.id} version ${m.version}`);
  } catch (e) { say(el, `not saved: ${e.message}`, true); markInvalid(e.fields); }
});
$("mission-upload").addEventListener("click", async () => {
  const el = $("mission-answer");
  if (!S.mission.id) return say(el, "save the mission first", true);
  if (S.selected === null) return say(el, "no vehicle", true);
  try {
    const job = await api("POST", `/api/vehicles/${S.selected}/upload`, { mission_id: S.mission.id, version: S.mission.version });
    const c = job.checks;
    S.uploadJob = { id: job.id, sid: S.selected, figures: `${c.waypoints} waypoints, ${fmt(c.distance_from_vehicle_m, 0, " m")} from the boat` };
    say(el, `upload started: ${c.waypoints} waypoints, ${fmt(c.distance_from_vehicle_m, 0, " m")} from the boat, longest leg ${fmt(c.longest_leg_m, 0, " m")}, ${fmt(c.total_length_m, 0, " m")} in all`);
  } catch (e) { say(el, e.message, true); }
});
$("mission-download").addEventListener("click", async () => {
  const el = $("mission-answer");
  try {
    const r = await api("GET", `/api/vehicles/${S.selected}/mission`);
    S.mission = newMission(r.document, { name: `from boat ${S.selected}` });
    $("mission-name").value = S.mission.name; missionChanged(true); panToMission();
    say(el, `downloaded ${r.items.length} items${r.warnings.length ? ` (${r.warnings.join("; ")})` : ""}`);
  } catch (e) { say(el, e.message, true); }
});
$("mission-compare").addEventListener("click", async () => {
  const el = $("mission-answer");
  if (!S.mission.id) return say(el, "save the mission first", true);
  try {
    const r = await api("GET", `/api/vehicles/${S.selected}/mission/compare?mission_id=${S.mission.id}&version=${S.mission.version}`);
    say(el, r.match ? `MATCH: boat ${S.selected} holds mission ${r.mission_id} v${r.version}` : `DIFFERENT: ${r.differences.join("; ")}`, !r.match);
  } catch (e) { say(el, e.message, true); }
});
$("mission-import").addEventListener("change", async (ev) => {
  const el = $("mission-answer"); const file = ev.target.files[0]; if (!file) return;
  const form = new FormData(); form.append("file", file);
  try {
    const m = await api("POST", "/api/missions/import", form, true);
    loadMission(m); await refreshMissionList(m.id);
    say(el, `imported as mission ${m.id}${m.warnings.length ? `; ${m.warnings.join("; ")}` : ""}`);
  } catch (e) { say(el, e.message, true); }
  ev.target.value = "";
});
for (const [id, fmtName] of [["mission-export-wpl", "waypoints"], ["mission-export-plan", "plan"]]) {
  $(id).addEventListener("click", () => {
    if (!S.mission.id) return say($("mission-answer"), "save the mission first", true);
    const f = S.mission.fence;
    if (fmtName === "waypoints" && (f.polygons.length || f.circles.length || S.mission.rally.length)) {
      return say($("mission-answer"), "a .waypoints file cannot hold the geofence and rally points: Export .plan", true);
    }
    location.href = `/api/missions/${S.mission.id}/export?format=${fmtName}&version=${S.mission.version}`;
  });
}

// ---------------------------------------------------------------- plots
// the y range: uPlot's own, and -1..1 with ticks while a series has no value yet (no companion)
const yRange = (self, min, max) => (min === null || max === null ? [-1, 1] : uPlot.rangeNum(min, max, 0.1, true));
const PLOT_HEIGHT = 230; // px of plot area (axes included, title and legend apart): readable on a laptop
function initPlots() {
  const size = (id) => ({ width: Math.max(240, $(id).clientWidth - 4), height: PLOT_HEIGHT });
  const mk = (id, title, unit, series, bands) => {
    const value = (digits, u) => (self, x) => (x === null || x === undefined ? "—" : `${x.toFixed(digits)}${u}`);
    const opts = { title, ...size(id), scales: { x: { time: true }, y: { range: yRange } }, cursor: { drag: { x: false, y: false } },
      series: [{ label: "time", value: (self, t) => (t === null || t === undefined ? "—" : new Date(t * 1000).toLocaleTimeString()) },
        ...series.map(([label, stroke, digits, u, scale, width]) => ({ label, stroke, width: width || 2, spanGaps: false, value: value(digits, u), scale: scale || "y" }))],
      axes: [{ stroke: "#000", grid: { stroke: "#ccc" }, ticks: { stroke: "#000" }, space: 95, label: "time (local)", labelSize: 20,
        values: (self, ticks) => ticks.map((t) => new Date(t * 1000).toLocaleTimeString([], { hour: "2-digit", minute: "2-digit", second: "2-digit" })) },
      { stroke: "#000", grid: { stroke: "#ccc" }, ticks: { stroke: "#000" }, space: 28, size: 60, label: unit, labelSize: 20 }],
      legend: { show: true, live: true }, bands: bands || [] };
    if (series.some((x) => x[4] === "ms")) { // a second scale on the right (the link plot's round trip)
      opts.scales.ms = { range: yRange };
      opts.axes.push({ scale: "ms", side: 1, stroke: "#000", grid: { show: false }, ticks: { stroke: "#000" }, size: 60 });
    }
    S.plots[id] = new uPlot(opts, [[], ...series.map(() => [])], $(id));
  };
  // the companion's estimate with its ±1-sigma band (series 3 and 4: xte_m ± xte_sd_m), shaded between them
  mk("plot-xte", "cross-track error", "metres", [["flight controller", "#0044cc", 2, " m"], ["MPC companion", "#e00000", 2, " m"],
    ["MPC +1σ", "rgba(224,0,0,0.35)", 2, " m", "y", 1], ["MPC −1σ", "rgba(224,0,0,0.35)", 2, " m", "y", 1]],
  [{ series: [3, 4], fill: "rgba(224,0,0,0.15)" }]);
  mk("plot-rudder", "rudder and companion command", "% / cmd_d", [["servo", "#000", 0, " %"], ["companion cmd_d", "#e00000", 1, ""]]);
  mk("plot-dist", "disturbance estimate", "yaw_dist", [["yaw_dist", "#7a2bb5", 3, ""]]);
  mk("plot-link", "link: frames lost, radio buffer free, round trip", "% (round trip: ms, right)", [["loss", "#e00000", 0, " %"],
    ["radio txbuf free", "#0044cc", 0, " %"], ["round trip", "#000", 0, " ms", "ms"]]);
  window.addEventListener("resize", () => { for (const [id, p] of Object.entries(S.plots)) p.setSize(size(id)); });
}
function plotLatest(p) { // the legend shows the newest values while the pointer is not over the plot
  const n = p.data[0].length;
  if (n && p.cursor.idx === null || (n && p.cursor.left < 0)) p.setLegend({ idx: n - 1 });
}
setInterval(() => { // the selected boat's history, or a replay's rows up to its time (S.replay: web/static/logs.js)
  if (!S.plotDirty || (S.selected === null && !S.replay)) return;
  S.plotDirty = false;
  const h = S.replay ? S.replay.rows : S.history[S.selected] || [];
  renderMessages();
  const col = (i) => h.map((r) => (r[i] === undefined ? null : r[i]));
  const named = (name) => (S.replay ? h.map(() => null) : col(S.columns.indexOf(name))); // a replay has no link figures
  const t = col(0);
  const xte = col(4), sd = col(8); // xte_companion_m, xte_sd_m (web.live.PLOT_COLUMNS, a replay's too)
  const edge = (sign) => xte.map((x, i) => (x === null || sd[i] === null ? null : x + sign * sd[i]));
  S.plots["plot-xte"].setData([t, col(3), xte, edge(1), edge(-1)]);
  S.plots["plot-rudder"].setData([t, col(5), col(6)]);
  S.plots["plot-dist"].setData([t, col(7)]);
  S.plots["plot-link"].setData([t, named("loss_pct"), named("txbuf"), named("latency_ms")]);
  for (const p of Object.values(S.plots)) plotLatest(p);
}, 250);

boot();
