/* The survey tool (Mission tab, "Survey"): draw the area by clicking its corners on the map (Finish shape closes it;
   a right-click takes the last corner back), draw or import exclusions, set spacing, angle, turn radius, speed,
   clearance and crosshatch; Preview asks the shore app to plan it (POST /api/plans/survey: the planner is
   gcs/survey.py, nothing is stored) and draws the path the boat will fly with its figures; "Use as mission" puts
   the planned waypoints in the editor, to be saved as a mission version with Save. A refusal is shown naming the
   field, and that input is marked. Any change to the area or the settings makes the preview stale: it is cleared
   and has to be made again before it can be used. Esc is not used: it is the EMERGENCY STOP on every page.
   An ES module of its own; it uses the page's api(), say(), missionChanged() and panToMission() (app.js) and the
   live map (window.shore.map). State in window.shore.survey (read by the browser tests). */
const $ = (id) => document.getElementById(id);
const MAX_FILE_BYTES = 2_000_000; // the route's body limit (web/limits.py)
const INPUTS = { spacing_m: "survey-spacing", angle_deg: "survey-angle", turn_radius_m: "survey-turn-radius",
  speed_m_s: "survey-speed", clearance_m: "survey-clearance", crosshatch: "survey-crosshatch" };
const STYLE = { area: { color: "#0a5c0a", weight: 3, fillOpacity: 0.08, interactive: false },
  exclusion: { color: "#b00000", weight: 3, fillColor: "#b00000", fillOpacity: 0.25, interactive: false },
  draft: { color: "#000", weight: 3, dashArray: "4 6", interactive: false },
  path: { color: "#7a2bb5", weight: 3, interactive: false } };

const V = { drawing: null, draft: [], area: null, exclusions: [], plan: null, busy: false, layers: null, draftLayer: null, pathLayer: null };

function S() { return window.shore; }
function answer(text, bad) { window.say($("survey-answer"), text, bad); }

function ensureMap() { // the map exists once signed in; the layers and the click handler are added on first use
  if (V.layers) return true;
  const map = S().map;
  if (!map) return false;
  V.layers = L.layerGroup().addTo(map); V.draftLayer = L.layerGroup().addTo(map); V.pathLayer = L.layerGroup().addTo(map);
  map.on("click", (ev) => {
    if (!V.drawing || (S().measure && S().measure.active)) return;
    V.draft.push({ lat: ev.latlng.lat, lon: ev.latlng.lng }); drawDraft();
  });
  map.on("contextmenu", () => { if (V.drawing && V.draft.length) { V.draft.pop(); drawDraft(); } });
  return true;
}

function drawDraft() {
  V.draftLayer.clearLayers();
  const pts = V.draft.map((p) => [p.lat, p.lon]);
  if (pts.length >= 2) V.draftLayer.addLayer(L.polyline(pts.length >= 3 ? [...pts, pts[0]] : pts, STYLE.draft));
  for (const p of pts) V.draftLayer.addLayer(L.circleMarker(p, { radius: 5, color: "#000", fillColor: "#fff", fillOpacity: 1, weight: 2, interactive: false }));
  $("survey-shapes").textContent = `drawing the ${V.drawing}: ${V.draft.length} corner${V.draft.length === 1 ? "" : "s"} (Finish shape when done)`;
}

function drawShapes() {
  if (!ensureMap()) return;
  V.layers.clearLayers();
  if (V.area) V.layers.addLayer(L.geoJSON(V.area, { style: STYLE.area, interactive: false }));
  for (const ex of V.exclusions) V.layers.addLayer(L.geoJSON(ex, { style: STYLE.exclusion, interactive: false }));
  const el = $("survey-shapes");
  el.classList.remove("bad");
  el.textContent = V.area ? `area set${V.exclusions.length ? `, ${V.exclusions.length} exclusion${V.exclusions.length === 1 ? "" : "s"}` : ""}` : "no area yet";
}

function stale() { // the area or a setting changed: the preview no longer holds
  if (!V.plan) return;
  V.plan = null; V.pathLayer && V.pathLayer.clearLayers();
  $("survey-use").disabled = true;
  $("survey-out").textContent = "changed since the preview: Preview again";
}

function setDrawing(kind) {
  if (!ensureMap()) return answer("the map is not ready yet", true);
  V.drawing = V.drawing === kind ? null : kind; V.draft = []; V.draftLayer.clearLayers();
  $("survey-draw-area").setAttribute("aria-pressed", String(V.drawing === "area"));
  $("survey-draw-exclusion").setAttribute("aria-pressed", String(V.drawing === "exclusion"));
  if (V.drawing) { $("survey-shapes").textContent = `drawing the ${V.drawing}: click its corners on the map`; answer(""); } else drawShapes();
}

function ring(points) { // {lat, lon} corners -> a closed GeoJSON ring of [lon, lat]
  const out = points.map((p) => [p.lon, p.lat]);
  return [...out, out[0]];
}

function finish() {
  if (!V.drawing) return answer("press Draw area or Draw exclusion first", true);
  if (V.draft.length < 3) return answer(`${V.drawing}: ${V.draft.length} corner${V.draft.length === 1 ? "" : "s"} clicked; a shape needs at least 3`, true);
  const polygon = { type: "Polygon", coordinates: [ring(V.draft)] };
  if (V.drawing === "area") V.area = polygon; else V.exclusions.push(polygon);
  const kind = V.drawing;
  V.drawing = null; V.draft = []; V.draftLayer.clearLayers();
  $("survey-draw-area").setAttribute("aria-pressed", "false"); $("survey-draw-exclusion").setAttribute("aria-pressed", "false");
  stale(); drawShapes(); answer(`${kind} set`);
}

async function importFile(ev, kind) {
  const file = ev.target.files[0]; ev.target.value = "";
  if (!file) return;
  if (file.size > MAX_FILE_BYTES) return answer(`${kind} file ${file.name}: ${(file.size / 1e6).toFixed(1)} MB, over the ${MAX_FILE_BYTES / 1e6} MB limit`, true);
  let obj;
  try { obj = JSON.parse(await file.text()); } catch (e) { return answer(`${kind} file ${file.name}: not JSON (${e.message})`, true); }
  if (!obj || !["Polygon", "MultiPolygon", "Feature", "FeatureCollection"].includes(obj.type)) {
    return answer(`${kind} file ${file.name}: type ${JSON.stringify(obj && obj.type)}; a GeoJSON Polygon, MultiPolygon, Feature or FeatureCollection is needed`, true);
  }
  try { L.geoJSON(obj); } catch (e) { return answer(`${kind} file ${file.name}: not GeoJSON Leaflet can draw (${e.message})`, true); }
  if (kind === "area") V.area = obj; else V.exclusions.push(obj);
  stale(); drawShapes();
  const bounds = L.geoJSON(obj).getBounds();
  if (bounds.isValid()) { S().follow = false; $("follow").setAttribute("aria-pressed", "false"); S().map.fitBounds(bounds.pad(0.1)); }
  answer(`${kind} imported from ${file.name}`);
}

function number(id) { const x = $(id).value.trim(); return x === "" ? null : Number(x); }

function markFields(err) {
  for (const id of Object.values(INPUTS)) $(id).classList.remove("invalid");
  const names = (err.fields || []).map((f) => (f.text || "").split(":")[0].trim()).concat((err.fields || []).map((f) => f.field));
  const m = /^\d+: ([A-Za-z_]+)/.exec(err.message || "");
  if (m) names.push(m[1]);
  for (const n of names) {
    const id = INPUTS[n] || INPUTS[{ "speed (m/s)": "speed_m_s" }[n]];
    if (id) { $(id).classList.add("invalid"); $(id).focus(); }
    if (/^(area|exclusions)/.test(String(n))) $("survey-shapes").classList.add("bad");
  }
}

function figures(p) {
  const min = p.time_s / 60;
  const warnings = p.warnings.length ? `\nwarnings: ${p.warnings.join("; ")}` : "";
  return `${p.line_count} lines at ${p.angle_deg.toFixed(1)}° · ${(p.length_m / 1000).toFixed(2)} km · ${min.toFixed(1)} min at ${p.speed_m_s} m/s · `
    + `${(p.coverage * 100).toFixed(1)} % of ${(p.area_m2 / 1e4).toFixed(2)} ha covered · ${p.waypoints} waypoints${warnings}`;
}

async function preview() {
  if (V.drawing) return answer(`finish the ${V.drawing} first (Finish shape)`, true);
  if (!V.area) { $("survey-shapes").classList.add("bad"); return answer("area: draw or import the area first", true); }
  if (V.busy) return;
  const body = { area: V.area, exclusions: V.exclusions, spacing_m: number(INPUTS.spacing_m), angle_deg: number(INPUTS.angle_deg),
    turn_radius_m: number(INPUTS.turn_radius_m) ?? 0, speed_m_s: number(INPUTS.speed_m_s), clearance_m: number(INPUTS.clearance_m) ?? 0,
    crosshatch: $(INPUTS.crosshatch).checked };
  V.busy = true; $("survey-preview").disabled = true; stale(); answer("planning…");
  markFields({});
  try {
    const p = await window.api("POST", "/api/plans/survey", body);
    V.plan = p;
    ensureMap(); V.pathLayer.clearLayers();
    V.pathLayer.addLayer(L.polyline(p.path, STYLE.path));
    for (const w of p.document.waypoints) V.pathLayer.addLayer(L.circleMarker([w.lat, w.lon], { radius: 3, color: "#7a2bb5", weight: 2, interactive: false }));
    $("survey-out").textContent = figures(p);
    $("survey-use").disabled = false;
    answer("preview ready: Use as mission puts it in the editor");
  } catch (e) {
    $("survey-out").textContent = "";
    answer(`not planned: ${e.message}`, true); markFields(e);
  } finally { V.busy = false; $("survey-preview").disabled = false; }
}

function useAsMission() {
  const p = V.plan;
  if (!p) return answer("Preview first", true);
  const mission = S().mission; // the editor's mission: its id and version stay, so Save makes a new version of it
  mission.waypoints = p.document.waypoints.map((w) => ({ ...w }));
  if (!$("mission-name").value.trim()) { $("mission-name").value = `survey ${p.line_count} lines`; mission.name = $("mission-name").value; }
  V.pathLayer.clearLayers(); // the editor's line shows it now
  window.missionChanged(true); window.panToMission();
  window.say($("mission-answer"), `survey in the editor: ${p.waypoints} waypoints (${figures(p).split("\n")[0]}); Save keeps it as a mission version`);
  answer("in the editor: press Save to keep it");
}

function clearAll() {
  Object.assign(V, { drawing: null, draft: [], area: null, exclusions: [] });
  if (V.draftLayer) V.draftLayer.clearLayers();
  $("survey-draw-area").setAttribute("aria-pressed", "false"); $("survey-draw-exclusion").setAttribute("aria-pressed", "false");
  stale(); drawShapes(); $("survey-out").textContent = ""; answer("");
}

$("survey-draw-area").addEventListener("click", () => setDrawing("area"));
$("survey-draw-exclusion").addEventListener("click", () => setDrawing("exclusion"));
$("survey-finish").addEventListener("click", finish);
$("survey-clear").addEventListener("click", clearAll);
$("survey-import-area").addEventListener("change", (ev) => importFile(ev, "area"));
$("survey-import-exclusion").addEventListener("change", (ev) => importFile(ev, "exclusion"));
$("survey-preview").addEventListener("click", preview);
$("survey-use").addEventListener("click", useAsMission);
for (const id of Object.values(INPUTS)) $(id).addEventListener("input", () => { $(id).classList.remove("invalid"); stale(); });
document.addEventListener("shore:login", () => { if (window.shore) window.shore.survey = V; });
if (window.shore) window.shore.survey = V;
