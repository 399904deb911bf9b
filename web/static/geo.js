/* Pure geodesy for the page (no DOM): distance and bearing between two points, and typed coordinates.
   The server checks every coordinate again (usvcore.geo); this is what the crew sees while typing. */

export const EARTH_RADIUS_M = 6371008.8; // the mean radius, as usvcore.geo.MEAN_EARTH_RADIUS_M

const rad = (d) => (d * Math.PI) / 180;

/** Great-circle distance (m, haversine on the mean radius) and initial true bearing (degrees 0-360) from a to b. */
export function distanceBearing(a, b) {
  const p1 = rad(a.lat), p2 = rad(b.lat), dp = p2 - p1, dl = rad(b.lon - a.lon);
  const h = Math.sin(dp / 2) ** 2 + Math.cos(p1) * Math.cos(p2) * Math.sin(dl / 2) ** 2;
  const distance_m = 2 * EARTH_RADIUS_M * Math.asin(Math.min(1, Math.sqrt(h)));
  const y = Math.sin(dl) * Math.cos(p2);
  const x = Math.cos(p1) * Math.sin(p2) - Math.sin(p1) * Math.cos(p2) * Math.cos(dl);
  const bearing_deg = ((Math.atan2(y, x) * 180) / Math.PI + 360) % 360;
  return { distance_m, bearing_deg };
}

export function formatDistance(m) { return m < 1000 ? `${m.toFixed(1)} m` : `${(m / 1000).toFixed(3)} km`; }
export function formatBearing(deg) { return `${deg.toFixed(1).padStart(5, "0")}°`; }

const AXES = {
  lat: { name: "latitude", max: 90, pos: "N", neg: "S" },
  lon: { name: "longitude", max: 180, pos: "E", neg: "W" },
};
// degrees, optional minutes, optional seconds (any of ° ' " ′ ″ or spaces between), optional hemisphere before or after
const DMS = /^([NSEW])?\s*([+-]?\d+(?:[.,]\d+)?)\s*(?:°)?\s*(?:(\d+(?:[.,]\d+)?)\s*(?:'|′)?\s*(?:(\d+(?:[.,]\d+)?)\s*(?:"|″|'')?)?)?\s*([NSEW])?$/i;

/** A typed latitude or longitude (axis "lat" or "lon") in decimal degrees; throws an Error naming what is wrong.
    Accepts 59.123456, -10.5, 59 7.406 N, 59°7'24.4"N, N 59 7.406, S 33.9 (hemisphere letter and sign not both). */
export function parseCoordinate(text, axis) {
  const ax = AXES[axis];
  const raw = String(text).trim();
  if (!raw) throw new Error(`${ax.name}: empty; type degrees such as ${axis === "lat" ? "59.123456 or 59 7.406 N" : "10.5 or 10 30.0 E"}`);
  const m = DMS.exec(raw);
  if (!m) throw new Error(`${ax.name} "${raw}": not a coordinate; type decimal degrees (${axis === "lat" ? "59.123456" : "10.5"}), degrees and minutes (${axis === "lat" ? "59 7.406 N" : "10 30.0 E"}) or degrees, minutes and seconds`);
  const [, before, degText, minText, secText, after] = m;
  if (before && after) throw new Error(`${ax.name} "${raw}": two hemisphere letters`);
  const hemi = (before || after || "").toUpperCase();
  if (hemi && hemi !== ax.pos && hemi !== ax.neg) throw new Error(`${ax.name} "${raw}": ${hemi} is not a ${ax.name} hemisphere (${ax.pos} or ${ax.neg})`);
  const num = (s) => Number(s.replace(",", "."));
  let deg = num(degText);
  const min = minText === undefined ? 0 : num(minText), sec = secText === undefined ? 0 : num(secText);
  if ((minText !== undefined && !Number.isInteger(deg)) || (secText !== undefined && !Number.isInteger(min))) throw new Error(`${ax.name} "${raw}": only the last part may have decimals`);
  if (min >= 60 || sec >= 60) throw new Error(`${ax.name} "${raw}": minutes and seconds must be below 60`);
  if (hemi && /^[+-]/.test(degText)) throw new Error(`${ax.name} "${raw}": give a sign or a hemisphere letter, not both`);
  const sign = deg < 0 || Object.is(deg, -0) || hemi === ax.neg ? -1 : 1;
  deg = Math.abs(deg) + min / 60 + sec / 3600;
  const value = sign * deg;
  if (!Number.isFinite(value) || Math.abs(value) > ax.max) throw new Error(`${ax.name} ${raw}: must be between -${ax.max} and ${ax.max} degrees`);
  return value;
}
