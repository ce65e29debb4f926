// Gait-cycle plots with plotly.js (vendored, global `Plotly`).
/* global Plotly */

export const COLORS = { left: "#d62728", right: "#1f77b4" };
const BAND = { left: "rgba(214,39,40,0.16)", right: "rgba(31,119,180,0.16)" };
export const JOINTS = ["hip", "knee", "ankle"];
export const PLANES = ["sagittal", "frontal", "transverse"];
export const PCT = Array.from({ length: 101 }, (_, i) => i);

const MOMENT_SIGN = {
  sagittal: { hip: "extensor +", knee: "extensor +", ankle: "plantarflexor +" },
  frontal: { hip: "abductor +", knee: "abductor +", ankle: "abductor +" },
  transverse: { hip: "internal rotator +", knee: "internal rotator +", ankle: "internal rotator +" },
};
const ANGLE_SIGN = {
  sagittal: { hip: "flexion +", knee: "flexion +", ankle: "dorsiflexion +" },
  frontal: { hip: "adduction +", knee: "adduction +", ankle: "adduction +" },
  transverse: { hip: "internal rotation +", knee: "internal rotation +", ankle: "internal rotation +" },
};

export const KINDS = {
  moments: { key: "moments_nm_per_kg", unit: "N·m/kg", sign: MOMENT_SIGN, planes: PLANES, label: "moment" },
  angles: { key: "angles_deg", unit: "deg", sign: ANGLE_SIGN, planes: PLANES, label: "angle" },
  powers: { key: "powers_w_per_kg", unit: "W/kg", sign: null, planes: ["total"], label: "power" },
};

export function yTitle(kind, joint, plane) {
  const k = KINDS[kind];
  const sign = k.sign ? ` (${k.sign[plane][joint]})` : " (generation +)";
  return `${k.unit}${sign}`;
}

/** Column `c` of a (101, 3) curve, or the curve itself if 1-D; nulls kept (gaps). */
export function column(curve, c) {
  if (!curve) return null;
  return curve.map((row) => (Array.isArray(row) ? row[c] : row));
}

/** Traces for one side's mean ± SD of one quantity. `name` prefixes the legend label. */
export function meanSdTraces({ mean, sd, side, name, dash = "solid", color, band = true, group }) {
  color = color || COLORS[side];
  group = group || `${name}${side}`;
  const traces = [];
  if (band && sd && mean) {
    const up = mean.map((m, i) => (m == null || sd[i] == null ? null : m + sd[i]));
    const lo = mean.map((m, i) => (m == null || sd[i] == null ? null : m - sd[i]));
    traces.push({ x: PCT, y: up, mode: "lines", line: { width: 0, color }, hoverinfo: "skip",
      showlegend: false, legendgroup: group, name: `${name} ${side} +SD` });
    traces.push({ x: PCT, y: lo, mode: "lines", line: { width: 0, color }, fill: "tonexty",
      fillcolor: band === true ? BAND[side] || "rgba(0,0,0,0.1)" : band, hoverinfo: "skip",
      showlegend: false, legendgroup: group, name: `${name} ${side} −SD` });
  }
  traces.push({ x: PCT, y: mean, mode: "lines", line: { color, width: 2, dash }, name: `${name} ${side}`.trim(),
    legendgroup: group, meta: { side },
    hovertemplate: `${name} ${side}: %{y:.3f} at %{x}%<extra></extra>` });
  return traces;
}

export function footOffShapes(offs) {
  const shapes = [];
  for (const [side, pct] of Object.entries(offs)) {
    if (pct == null) continue;
    shapes.push({ type: "line", xref: "x", yref: "paper", x0: pct, x1: pct, y0: 0, y1: 1,
      line: { color: COLORS[side] || "#666", width: 1.2, dash: "dot" } });
  }
  return shapes;
}

const CONFIG = { displaylogo: false, responsive: true,
  modeBarButtonsToRemove: ["select2d", "lasso2d", "autoScale2d"],
  toImageButtonOptions: { format: "png", scale: 2 } };

/** Draw one panel; `legend` shows the legend on this panel only. */
export function drawPanel(div, traces, { title, ytitle, shapes = [], legend = false, xtitle = "% gait cycle", filename, xrange = [0, 100] }) {
  const layout = {
    title: { text: title, font: { size: 13 }, x: 0.02, y: 0.97 },
    margin: { l: 58, r: 8, t: 28, b: legend ? 64 : 38 },
    xaxis: { title: { text: xtitle, font: { size: 11 } }, range: xrange, zeroline: false },
    yaxis: { title: { text: ytitle, font: { size: 10 } }, zeroline: true, zerolinecolor: "#bbb" },
    shapes, showlegend: legend, hovermode: "x unified",
    legend: { orientation: "h", y: -0.42, font: { size: 10 } },
    font: { family: "system-ui, sans-serif", size: 11 },
    paper_bgcolor: "#fff", plot_bgcolor: "#fff",
  };
  const cfg = Object.assign({}, CONFIG, { toImageButtonOptions: Object.assign({}, CONFIG.toImageButtonOptions, { filename: filename || title }) });
  return Plotly.react(div, traces, layout, cfg);
}

/** Clicking a legend entry in any panel of `divs` toggles that group in every panel. */
export function syncLegends(divs) {
  for (const d of divs) {
    d.on("plotly_legendclick", (ev) => {
      const group = ev.data[ev.curveNumber].legendgroup;
      const hidden = ev.data[ev.curveNumber].visible === "legendonly";
      for (const other of divs) {
        const idx = other.data.map((t, i) => (t.legendgroup === group ? i : -1)).filter((i) => i >= 0);
        if (idx.length) Plotly.restyle(other, { visible: hidden ? true : "legendonly" }, idx);
      }
      return false;
    });
  }
}

/** Resample a per-frame series y (n) at time t (n) onto 0..100 % of [t0, t1] (linear, nulls kept). */
export function resampleCycle(t, y, t0, t1) {
  const out = [];
  let j = 0;
  for (let i = 0; i <= 100; i++) {
    const ti = t0 + ((t1 - t0) * i) / 100;
    while (j < t.length - 2 && t[j + 1] < ti) j++;
    const a = y[j], b = y[j + 1];
    if (a == null || b == null || t[j + 1] === t[j]) { out.push(null); continue; }
    const w = Math.min(1, Math.max(0, (ti - t[j]) / (t[j + 1] - t[j])));
    out.push(a + w * (b - a));
  }
  return out;
}

/** Mean over rows (cycles), ignoring nulls; null where no cycle has a value. */
export function meanOf(rows) {
  if (!rows.length) return null;
  return rows[0].map((_, i) => {
    const v = rows.map((r) => r[i]).filter((x) => x != null);
    return v.length ? v.reduce((a, b) => a + b, 0) / v.length : null;
  });
}

export const CORRIDOR_FILL = "rgba(110,110,110,0.22)";
export const SPAN_FILL = "rgba(255,160,0,0.25)";

/** A grey normative band, mean ± SD (101 points each, nulls kept as gaps): two traces with
 * meta.corridor, to be put behind the curves with addBehind. */
export function corridorTraces(mean, sd, { name = "normal corridor", showlegend = false } = {}) {
  const up = mean.map((m, i) => (m == null || sd[i] == null ? null : m + sd[i]));
  const lo = mean.map((m, i) => (m == null || sd[i] == null ? null : m - sd[i]));
  const base = { x: PCT, mode: "lines", line: { width: 0, color: "#888" }, hoverinfo: "skip", legendgroup: "corridor" };
  return [
    Object.assign({}, base, { y: up, showlegend: false, name: `${name} +SD`, meta: { corridor: true } }),
    Object.assign({}, base, { y: lo, fill: "tonexty", fillcolor: CORRIDOR_FILL, showlegend, name, meta: { corridor: true } }),
  ];
}

/** Insert traces at the bottom of a drawn panel, so that they lie behind everything it shows. */
export function addBehind(div, traces) {
  return Plotly.addTraces(div, traces, traces.map((_, i) => i));
}

/** Shaded spans across a panel's height (e.g. SPM clusters): [{start_pct, end_pct}] -> rect shapes. */
export function spanShapes(spans, { fill = SPAN_FILL, name = "span" } = {}) {
  return spans.map((s) => ({ type: "rect", xref: "x", yref: "paper", x0: s.start_pct, x1: s.end_pct, y0: 0, y1: 1,
    fillcolor: fill, line: { width: 0 }, layer: "below", name }));
}

/** Add shapes and corner notes to a drawn panel, keeping the ones it has. */
export function addShapes(div, shapes, notes = []) {
  const annotations = notes.map((text, i) => ({ text, xref: "paper", yref: "paper", x: 0.99, y: 0.99 - 0.09 * i,
    xanchor: "right", yanchor: "top", showarrow: false, font: { size: 10, color: "#444" }, bgcolor: "rgba(255,255,255,0.75)" }));
  return Plotly.relayout(div, { shapes: [...(div.layout.shapes || []), ...shapes],
    annotations: [...(div.layout.annotations || []), ...annotations] });
}

/** The credit line of a normative set: what the grey band is, its source and licence. */
export function corridorCredit(norms) {
  if (!norms) return "";
  const what = norms.kind === "controls" ? `${norms.name} (${norms.summary.n_trials} trials of ${norms.summary.n_subjects} subject(s))`
    : `${norms.name}${norms.speed ? ` · ${norms.speed} speed` : ""}`;
  return `Grey band: ${what}, mean ± 1 SD. Source: ${norms.source}. Licence: ${norms.licence}.`;
}
