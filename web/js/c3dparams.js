// Read a C3D file's parameter section in the browser (no point data) to pre-fill the
// anthropometrics form. Handles Intel (84), DEC (85) and MIPS (86, big-endian) processors.

function makeReader(view, proc) {
  const little = proc !== 86;
  return {
    i8: (o) => view.getInt8(o),
    u8: (o) => view.getUint8(o),
    i16: (o) => view.getInt16(o, little),
    f32(o) {
      if (proc !== 85) return view.getFloat32(o, little);
      // DEC (VAX F-float): swap the 16-bit words to get IEEE bits, then divide by 4.
      const b = new DataView(new ArrayBuffer(4));
      b.setUint8(0, view.getUint8(o + 2)); b.setUint8(1, view.getUint8(o + 3));
      b.setUint8(2, view.getUint8(o)); b.setUint8(3, view.getUint8(o + 1));
      const v = b.getFloat32(0, true) / 4;
      return v;
    },
  };
}

/** Parameters as {GROUP: {NAME: value}}; value: number | string | array (first dimension fastest). */
export function parseC3DParameters(buffer) {
  const view = new DataView(buffer);
  if (buffer.byteLength < 1024 || view.getUint8(1) !== 0x50) throw new Error("This is not a C3D file.");
  const start = (view.getUint8(0) - 1) * 512;
  if (start < 512 || start + 4 > buffer.byteLength) throw new Error("The C3D parameter section is missing.");
  const proc = view.getUint8(start + 3);
  if (![84, 85, 86].includes(proc)) throw new Error("Unknown C3D processor type.");
  const r = makeReader(view, proc);
  const groups = {}, names = {};
  const params = [];
  const end = Math.min(buffer.byteLength, start + 512 * Math.max(1, view.getUint8(start + 2)));
  let p = start + 4;
  const text = (o, n) => { let s = ""; for (let i = 0; i < n; i++) s += String.fromCharCode(view.getUint8(o + i)); return s; };
  while (p + 2 < end) {
    const nlen = Math.abs(r.i8(p));
    if (nlen === 0) break;
    const gid = r.i8(p + 1);
    const name = text(p + 2, nlen).trim().toUpperCase();
    const offPos = p + 2 + nlen;
    const next = r.i16(offPos);
    const body = offPos + 2;
    if (gid < 0) {
      names[-gid] = name;
    } else {
      const type = r.i8(body);
      const ndim = r.u8(body + 1);
      const dims = [];
      for (let i = 0; i < ndim; i++) dims.push(r.u8(body + 2 + i));
      const data = body + 2 + ndim;
      const count = dims.reduce((a, b) => a * b, 1);
      let value;
      if (type === -1) {
        if (ndim <= 1) value = text(data, ndim ? dims[0] : 1).trim();
        else {
          const w = dims[0], n = count / w;
          value = [];
          for (let i = 0; i < n; i++) value.push(text(data + i * w, w).trim());
        }
      } else {
        const size = Math.abs(type);
        const read = size === 4 ? r.f32 : size === 2 ? r.i16 : r.u8;
        const vals = [];
        for (let i = 0; i < count; i++) vals.push(read(data + i * size));
        value = ndim === 0 ? vals[0] : vals;
      }
      params.push([gid, name, value]);
    }
    if (next === 0) break;
    p = offPos + next;
  }
  for (const [gid, name, value] of params) {
    const g = names[gid] || `GROUP${gid}`;
    (groups[g] = groups[g] || {})[name] = value;
  }
  return groups;
}

// The same names and unit rule as the server's reader (core/io/c3d.py `_subject`): keys compared
// without spaces/underscores, lower case; zeros are unknown; a length above 3 is in mm.
const FIELDS = [
  ["mass_kg", ["bodymass", "weight", "mass"], false],
  ["height_m", ["height", "bodyheight"], true],
  ["leg_length_left_m", ["lleglength", "leglengthleft"], true],
  ["leg_length_right_m", ["rleglength", "leglengthright"], true],
  ["knee_width_left_m", ["lkneewidth", "kneewidthleft"], true],
  ["knee_width_right_m", ["rkneewidth", "kneewidthright"], true],
  ["ankle_width_left_m", ["lanklewidth", "anklewidthleft"], true],
  ["ankle_width_right_m", ["ranklewidth", "anklewidthright"], true],
  ["inter_asis_m", ["interasisdistance", "interasis", "asisdistance"], true],
  ["marker_diameter_m", ["markerdiameter"], true],
];

/** Anthropometrics in SI from PROCESSING (over SUBJECTS), or {} if absent. */
export function anthropometrics(groups) {
  const found = {};
  for (const g of ["SUBJECTS", "PROCESSING"]) {
    for (const [key, value] of Object.entries(groups[g] || {})) {
      const v = Array.isArray(value) ? value[0] : value;
      if (typeof v === "number" && Number.isFinite(v)) found[key.replace(/[ _]/g, "").toLowerCase()] = v;
    }
  }
  const out = {};
  for (const [field, keys, isLength] of FIELDS) {
    let v = null;
    for (const k of keys) if (found[k] != null && found[k] !== 0) { v = found[k]; break; }
    if (v == null || v <= 0) continue;
    if (isLength && v > 3) v /= 1000;
    out[field] = Math.round(v * 1e6) / 1e6;
  }
  return out;
}
