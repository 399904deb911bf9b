/* The geofence tool (Mission tab, "Geofence and rally points"): the mission's own fence and rally points, drawn on
   the map and kept in the mission document (window.shore.mission.fence / .rally; Save stores them with the mission,
   Upload sends them with it, and the shore app refuses an upload whose waypoints or legs leave the fence).
   Keep-in / keep-out polygon: click the corners, then Finish shape (a right-click takes the last corner back).
   Keep-in / keep-out circle: type the radius, then click the centre. Rally point: click it. The shapes are drawn by
   app.js (drawFence). State in window.shore.fenceTool (read by the browser tests). */
const $ = (id) => document.getElementById(id);
const BUTTONS = { "fence-draw-in": "keep-in polygon", "fence-draw-out": "keep-out polygon", "fence-circle-in": "keep-in circle",
  "fence-circle-out": "keep-out circle", "fence-rally": "rally point" };
const DRAFT = { color: "#000", weight: 3, dashArray: "4 6", interactive: false };

export function installFence(S, missionChanged) {
  const T = S.fenceTool = { drawing: null, draft: [], layer: L.layerGroup().addTo(S.map) };
  const answer = (text, bad) => window.say($("fence-answer"), text, bad);
  const pressed = () => { for (const [id, kind] of Object.entries(BUTTONS)) $(id).setAttribute("aria-pressed", String(T.drawing === kind)); };
  const drawDraft = () => {
    T.layer.clearLayers();
    const pts = T.draft.map((p) => [p.lat, p.lon]);
    if (pts.length >= 2) T.layer.addLayer(L.polyline(pts.length >= 3 ? [...pts, pts[0]] : pts, DRAFT));
    for (const p of pts) T.layer.addLayer(L.circleMarker(p, { radius: 5, color: "#000", fillColor: "#fff", fillOpacity: 1, weight: 2, interactive: false }));
  };
  const done = (text) => { T.drawing = null; T.draft = []; T.layer.clearLayers(); pressed(); missionChanged(false); answer(`${text}; Save to keep it`); };
  const start = (kind) => {
    T.drawing = T.drawing === kind ? null : kind; T.draft = []; T.layer.clearLayers(); pressed();
    if (!T.drawing) return answer("");
    answer(kind.endsWith("polygon") ? `${kind}: click its corners on the map, then Finish shape`
      : kind.endsWith("circle") ? `${kind}: click its centre on the map (radius ${$("fence-radius").value} m)` : "rally point: click it on the map");
  };
  for (const [id, kind] of Object.entries(BUTTONS)) $(id).addEventListener("click", () => start(kind));
  S.map.on("click", (ev) => {
    if (!T.drawing) return;
    const p = { lat: ev.latlng.lat, lon: ev.latlng.lng };
    if (T.drawing === "rally point") { S.mission.rally.push(p); return done(`rally point ${S.mission.rally.length} added`); }
    if (T.drawing.endsWith("circle")) {
      const radius = Number($("fence-radius").value);
      if (!(radius > 0)) { $("fence-radius").classList.add("invalid"); return answer("radius (m): a number of metres > 0", true); }
      $("fence-radius").classList.remove("invalid");
      S.mission.fence.circles.push({ inclusion: T.drawing.startsWith("keep-in"), center: p, radius_m: radius });
      return done(`${T.drawing} of ${radius} m added`);
    }
    T.draft.push(p); drawDraft();
  });
  S.map.on("contextmenu", () => { if (T.draft.length) { T.draft.pop(); drawDraft(); } });
  $("fence-finish").addEventListener("click", () => {
    if (!T.drawing || !T.drawing.endsWith("polygon")) return answer("press Keep-in polygon or Keep-out polygon first", true);
    if (T.draft.length < 3) return answer(`${T.drawing}: ${T.draft.length} corners clicked; a polygon needs at least 3`, true);
    S.mission.fence.polygons.push({ inclusion: T.drawing === "keep-in polygon", polygon: T.draft });
    done(`${T.drawing} of ${T.draft.length} corners added`);
  });
  $("fence-clear").addEventListener("click", () => {
    S.mission.fence = { polygons: [], circles: [] }; S.mission.rally = [];
    done("fence and rally points cleared");
  });
}
