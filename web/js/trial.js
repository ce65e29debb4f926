import { api, el, header, qs, showError, waitJob } from "./api.js";
import { cycleGrid } from "./grid.js";
import { COLORS, addBehind, addShapes, corridorCredit, corridorTraces, drawPanel, meanOf, resampleCycle } from "./plots.js";
import { tabs } from "./tabs.js";
import { jobText } from "./trials.js";

header("dashboard");
const $ = (id) => document.getElementById(id);
const trialId = qs("id");
let result = null;
let current = "moments";
let corridors = null; // GET /api/v1/trials/{id}/corridors?norms=... of the chosen normative set

/** Plug-in Gait's stored per-frame curves, cut into this trial's cycles: side -> {mean: {joint: 101x3}}. */
function referenceCycles(res, key) {
  const out = {};
  if (!res.reference || !res.reference.sides) return out;
  for (const side of ["left", "right"]) {
    const ref = res.reference.sides[side] && res.reference.sides[side][key];
    const cycles = res.sides[side] ? res.sides[side].cycles || [] : [];
    if (!ref || !cycles.length) continue;
    const mean = {};
    // PiG's stored moment components map onto our planes with reference.plane_sign
    // (its transverse moment is + for an external rotator; ours for an internal one).
    const sign = key === "moments_nm_per_kg" && res.reference.plane_sign ? res.reference.plane_sign : [1, 1, 1];
    for (const [joint, frames] of Object.entries(ref)) {
      const cols = [0, 1, 2].map((c) => meanOf(cycles.map((cy) =>
        resampleCycle(res.time_s, frames.map((r) => (r == null ? null : Array.isArray(r) ? sign[c] * r[c] : r)),
          cy.start_s, cy.end_s))));
      mean[joint] = cols[0].map((_, i) => cols.map((col) => col[i]));
    }
    out[side] = { mean };
  }
  return out;
}

function series(kind) {
  const key = { moments: "moments_nm_per_kg", angles: "angles_deg", powers: "powers_w_per_kg" }[kind];
  const band = $("bands").checked;
  const list = [];
  for (const side of ["left", "right"]) {
    const s = result.sides[side];
    if (!s || !s.cycle_mean || !s.cycle_mean.n_cycles) continue;
    list.push({ name: "", side, mean: s.cycle_mean[key], sd: band ? s.cycle_sd[key] : null, band });
  }
  if ($("reference").checked && kind !== "powers") {
    for (const [side, r] of Object.entries(referenceCycles(result, key))) {
      list.push({ name: "file (PiG)", side, mean: r.mean, sd: null, band: false, dash: "dash", group: `ref${side}` });
    }
  }
  return list;
}

async function drawGrf() {
  const box = $("plots");
  box.className = "grid3";
  box.replaceChildren();
  const names = ["Fx anterior", "Fy left", "Fz vertical"];
  const jobs = [];
  for (const c of [0, 1, 2]) {
    const div = el("div", { class: "panel", "data-kind": "grf", "data-axis": String(c), role: "figure", "aria-label": `Ground reaction ${names[c]}` });
    box.append(div);
    const traces = [];
    for (const side of ["left", "right"]) {
      const g = result.ground_reaction && result.ground_reaction[side];
      if (!g || !g.force_n) continue;
      traces.push({ x: result.time_s, y: g.force_n.map((r) => (r ? r[c] : null)), mode: "lines", name: side,
        line: { color: COLORS[side], width: 1.6 }, hovertemplate: `${side}: %{y:.0f} N at %{x:.2f} s<extra></extra>` });
    }
    jobs.push(drawPanel(div, traces, { title: `Ground reaction ${names[c]}`, ytitle: "N (on the foot, lab frame)",
      xtitle: "time, s", legend: c === 0, xrange: null, filename: `trial-${trialId}-grf-${c}` }));
  }
  await Promise.all(jobs);
}

async function draw() {
  if (!result) return;
  const box = $("plots");
  if (current === "grf") { await drawGrf(); return; }
  const footOff = {};
  for (const side of ["left", "right"]) {
    const m = result.sides[side] && result.sides[side].cycle_mean;
    if (m && m.foot_off_pct != null) footOff[side] = m.foot_off_pct;
  }
  const divs = await cycleGrid(box, current, series(current), { footOff, filename: `trial-${trialId}` });
  await drawCorridors(divs, current);
  box.dataset.ready = current;
}

/** The chosen normal corridor as a grey band behind each curve it covers, and how much of the
 * mean cycle lies outside it (per side) in the panel's corner. */
async function drawCorridors(divs, kind) {
  if ($("norms-credit")) $("norms-credit").textContent = corridors ? corridorCredit(corridors.norms) : "";
  if (!corridors) return;
  const key = { moments: "moments_nm_per_kg", angles: "angles_deg", powers: "powers_w_per_kg" }[kind];
  const jobs = [];
  let legend = true;
  for (const div of divs) {
    const bySide = {};
    for (const side of ["left", "right"]) {
      const e = corridors.sides[side]?.[key]?.[div.dataset.joint]?.[div.dataset.plane];
      if (e) bySide[side] = e;
    }
    const sides = Object.keys(bySide);
    if (!sides.length) continue;
    // An imported set applies to both sides (one band); a lab corridor has one per side.
    const bands = bySide.left && bySide.right && bySide.left.side === null ? [bySide.left] : sides.map((s) => bySide[s]);
    const traces = bands.flatMap((c) => corridorTraces(c.mean, c.sd, { name: "normal ± 1 SD", showlegend: legend && c === bands[0] }));
    legend = false;
    jobs.push(addBehind(div, traces));
    const outside = sides.filter((s) => bySide[s].fraction_outside != null)
      .map((s) => `${s[0].toUpperCase()} ${Math.round(100 * bySide[s].fraction_outside)} %`);
    if (outside.length) jobs.push(addShapes(div, [], [`outside ±1 SD: ${outside.join(", ")}`]));
    div.dataset.corridor = "1";
  }
  await Promise.all(jobs);
}

/** The "Normal corridor" choice next to the plot options (imported sets and the lab's controls). */
async function normsChoice() {
  const sel = el("select", { id: "norms" }, el("option", { value: "", text: "none" }));
  for (const n of await api("/api/v1/norms")) {
    if (n.n_corridors) sel.append(el("option", { value: String(n.id), text: n.kind === "controls" ? `${n.name} (this lab)` : `${n.name}${n.speed ? " · " + n.speed : ""}` }));
  }
  $("bands").closest(".row").append(el("label", { class: "inline", for: "norms" }, "Normal corridor ", sel));
  $("plots").before(el("p", { id: "norms-credit", class: "muted" }));
  const load = async () => {
    showError("error", null);
    try {
      corridors = sel.value ? await api(`/api/v1/trials/${trialId}/corridors?norms=${encodeURIComponent(sel.value)}`) : null;
    } catch (e) { corridors = null; showError("error", e); }
    await draw();
  };
  sel.addEventListener("change", load);
  if (qs("norms")) { sel.value = qs("norms"); if (sel.value) await load(); }
}

function notes() {
  const items = [];
  const counts = [];
  for (const side of ["left", "right"]) {
    const s = result.sides[side];
    const n = s && s.cycle_mean ? s.cycle_mean.n_cycles : 0;
    counts.push(`${side}: ${n} cycle${n === 1 ? "" : "s"}`);
    if (!n) items.push(`No complete gait cycle on the ${side} side (two foot strikes of that foot are needed), so its curves are not shown.`);
    else if (s.cycles.some((c) => !c.valid)) items.push(`Some ${side} cycles include frames where the foot was not on one plate alone: the moments of those frames are not trustworthy (they are excluded from comparisons).`);
  }
  $("cycles").textContent = counts.join(", ");
  $("notes").replaceChildren(...items.map((t) => el("p", { class: "notice", text: t })));
}

function downloads() {
  const links = [
    ["CSV (per frame)", `/api/v1/trials/${trialId}/exports/csv`],
    ["C3D with gaitid outputs", `/api/v1/trials/${trialId}/exports/c3d`],
    ["OpenSim angles (.mot)", `/api/v1/trials/${trialId}/exports/mot`],
    ["OpenSim moments (.sto)", `/api/v1/trials/${trialId}/exports/sto`],
    ["Result JSON", `/api/v1/trials/${trialId}/result`],
  ];
  $("downloads").replaceChildren(...links.map(([text, href]) => el("a", { href, text, download: "" })));
}

async function main() {
  if (!trialId) { showError("error", new Error("No trial given: open a trial from the dashboard.")); return; }
  try {
    const trial = await api(`/api/v1/trials/${trialId}`);
    $("title").textContent = `Trial results: ${trial.original_name}`;
    document.title = `${trial.original_name} · gaitid`;
    if (trial.job && trial.job.status !== "done") {
      const job = await waitJob(trial.job.id, (j) => { $("status").textContent = `Analysis ${jobText(j)}.`; });
      if (job.status === "failed") { showError("error", new Error(`The analysis failed: ${job.error_message || job.error_code}`)); return; }
    }
    $("status").textContent = "";
    result = await api(`/api/v1/trials/${trialId}/result`);
    $("results").hidden = false;
    if (result.reference) $("reference-label").hidden = false;
    notes();
    downloads();
    await normsChoice();
    $("replay").src = `/viewer/viser/?playbackPath=${encodeURIComponent(`/api/v1/trials/${trialId}/replay`)}`;
    await draw();
  } catch (e) {
    showError("error", e);
  }
}

tabs(document.querySelector('[role="tablist"]'), (tab) => {
  current = tab.dataset.kind;
  $("plots").setAttribute("aria-labelledby", tab.id);
  $("reference").disabled = current === "powers" || current === "grf";
  draw();
});
$("reference").addEventListener("change", draw);
$("bands").addEventListener("change", draw);
main();
