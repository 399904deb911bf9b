/* Typed coordinates for any waypoint: the lat, lon cell of the waypoint table opens a dialog to type them (decimal
   degrees, degrees and minutes, or degrees, minutes and seconds, with N/S/E/W or a sign), and "Add by coordinates"
   appends a typed waypoint. A bad value is refused in the dialog naming the field and why; nothing changes until
   both are good. The shore app checks them again when the mission is saved. */
import { parseCoordinate } from "/static/geo.js";

export function installWaypointCoords(S, missionChanged) {
  const $ = (id) => document.getElementById(id);
  const dialog = $("coord-dialog"), form = $("coord-form"), lat = $("coord-lat"), lon = $("coord-lon"), error = $("coord-error");
  let index = null; // the waypoint being edited, or null: a new one

  function open(i) {
    index = i;
    const w = i === null ? null : S.mission.waypoints[i];
    $("coord-title").textContent = i === null ? "New waypoint" : `Waypoint ${i + 1}`;
    lat.value = w ? w.lat.toFixed(7) : ""; lon.value = w ? w.lon.toFixed(7) : "";
    error.textContent = "";
    dialog.showModal(); lat.focus(); lat.select();
  }
  $("wp-table").addEventListener("click", (ev) => {
    const cell = ev.target.closest("button.coord");
    if (cell) open(Number(cell.dataset.index));
  });
  $("wp-add-typed").addEventListener("click", () => open(null));
  $("coord-cancel").addEventListener("click", () => dialog.close());
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    let value;
    try { value = { lat: parseCoordinate(lat.value, "lat"), lon: parseCoordinate(lon.value, "lon") }; } catch (e) {
      error.textContent = e.message; return;
    }
    const wps = S.mission.waypoints;
    if (index === null) wps.push({ ...value, speed_m_s: null });
    else if (wps[index]) Object.assign(wps[index], value);
    else { error.textContent = `waypoint ${index + 1} is gone (the mission changed): close and try again`; return; }
    dialog.close();
    missionChanged(true);
  });
}
