/* The measuring tool: with "Measure" on, two clicks on the map give the distance and true bearing from the first to
   the second, drawn on the map and written under the tools; a third click starts a new measurement. Cleared by the
   Measure button (off) or a right-click on the map. Esc is not used: it is the EMERGENCY STOP on every page.
   While it is on, map clicks measure only (no waypoint is added). State in window.shore.measure (browser tests). */
import { distanceBearing, formatBearing, formatDistance } from "/static/geo.js";

export function installMeasure(S) {
  const map = S.map, button = document.getElementById("measure-mode"), out = document.getElementById("measure-out");
  const layer = L.layerGroup().addTo(map);
  const m = (S.measure = { active: false, a: null, b: null, distance_m: null, bearing_deg: null });

  function clear() {
    layer.clearLayers();
    Object.assign(m, { a: null, b: null, distance_m: null, bearing_deg: null });
    out.textContent = m.active ? "click the first point" : "";
    out.hidden = !m.active;
  }
  function point(p) { layer.addLayer(L.circleMarker([p.lat, p.lon], { radius: 6, color: "#000", fillColor: "#ffd400", fillOpacity: 1, weight: 3, interactive: false })); }
  function measure(p) {
    if (m.b) clear(); // a third click: a new measurement
    if (!m.a) { m.a = p; point(p); out.textContent = "click the second point"; return; }
    m.b = p; point(p);
    const { distance_m, bearing_deg } = distanceBearing(m.a, m.b);
    Object.assign(m, { distance_m, bearing_deg });
    const text = `${formatDistance(distance_m)} · bearing ${formatBearing(bearing_deg)} true`;
    layer.addLayer(L.polyline([[m.a.lat, m.a.lon], [m.b.lat, m.b.lon]], { color: "#000", weight: 3, dashArray: "2 6", interactive: false })
      .bindTooltip(text, { permanent: true, direction: "center", className: "measure-label" }));
    out.textContent = `${text} (right-click or Measure to clear)`;
  }
  button.addEventListener("click", () => {
    m.active = !m.active;
    button.setAttribute("aria-pressed", String(m.active));
    clear();
  });
  map.on("click", (ev) => { if (m.active) measure({ lat: ev.latlng.lat, lon: ev.latlng.lng }); });
  map.on("contextmenu", () => { if (m.active) clear(); });
}
