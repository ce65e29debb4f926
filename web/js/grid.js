// A grid of gait-cycle panels: rows hip/knee/ankle, columns sagittal/frontal/transverse.
import { JOINTS, KINDS, column, drawPanel, footOffShapes, meanSdTraces, syncLegends, yTitle } from "./plots.js";

/**
 * series: [{name, side, mean: {joint: (101, 3) | (101,)}, sd: same | null, dash, color, band}]
 * footOff: {left: pct, right: pct}. Returns the panel divs.
 */
export async function cycleGrid(container, kind, series, { footOff = {}, filename = "gaitid" } = {}) {
  const k = KINDS[kind];
  container.className = k.planes.length === 3 ? "grid3" : "grid3";
  container.replaceChildren();
  const divs = [];
  const jobs = [];
  let first = true;
  for (const joint of JOINTS) {
    for (const [c, plane] of k.planes.entries()) {
      const div = document.createElement("div");
      div.className = "panel";
      div.dataset.joint = joint;
      div.dataset.plane = plane;
      div.dataset.kind = kind;
      div.setAttribute("role", "figure");
      const title = `${joint[0].toUpperCase() + joint.slice(1)} ${plane === "total" ? "" : plane + " "}${k.label}`;
      div.setAttribute("aria-label", title);
      container.append(div);
      const traces = [];
      for (const s of series) {
        const mean = s.mean && s.mean[joint] ? column(s.mean[joint], c) : null;
        if (!mean) continue;
        const sd = s.sd && s.sd[joint] ? column(s.sd[joint], c) : null;
        traces.push(...meanSdTraces({ mean, sd, side: s.side, name: s.name, dash: s.dash, color: s.color,
          band: s.band === undefined ? true : s.band, group: s.group }));
      }
      jobs.push(drawPanel(div, traces, { title, ytitle: yTitle(kind, joint, plane), shapes: footOffShapes(footOff),
        legend: first, filename: `${filename}-${joint}-${plane}-${kind}` }));
      first = false;
      divs.push(div);
    }
  }
  await Promise.all(jobs);
  syncLegends(divs);
  return divs;
}
