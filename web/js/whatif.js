import { api, el, header, qs, showError, waitJob } from "./api.js";
import { cycleGrid } from "./grid.js";
import { jobText } from "./trials.js";

header("dashboard");
const $ = (id) => document.getElementById(id);
const trialId = qs("id");
const SEGMENTS = ["thigh", "shank", "foot"];
let original = null;

for (const seg of SEGMENTS) {
  const mass = el("input", { id: `mass-${seg}`, type: "number", step: "0.05", min: "0", max: "10", value: "1", "aria-label": `${seg} mass multiplier` });
  const move = el("input", { id: `move-${seg}`, type: "checkbox", "aria-label": `move the ${seg} centre of mass` });
  const com = el("input", { id: `com-${seg}`, type: "range", min: "0", max: "1", step: "0.05", value: "0.5", disabled: true,
    "aria-label": `${seg} centre of mass position, 0 proximal to 1 distal` });
  const comOut = el("output", { for: `com-${seg}`, text: "0.50" });
  const len = el("input", { id: `len-${seg}`, type: "number", step: "0.01", min: "0.5", max: "1.5", value: "1", "aria-label": `${seg} length scale` });
  move.addEventListener("change", () => { com.disabled = !move.checked; });
  com.addEventListener("input", () => { comOut.textContent = Number(com.value).toFixed(2); });
  $("segments").append(el("tr", {}, el("th", { scope: "row", text: seg }), el("td", {}, mass), el("td", {}, move),
    el("td", {}, com, " ", comOut), el("td", {}, len)));
}

function params() {
  const sides = $("side").value === "both" ? ["left", "right"] : [$("side").value];
  const segments = {};
  for (const side of sides) {
    for (const seg of SEGMENTS) {
      const entry = {};
      const m = Number($(`mass-${seg}`).value), l = Number($(`len-${seg}`).value);
      if (!(m >= 0) || !(l > 0)) throw new Error(`The ${seg} values must be positive numbers.`);
      if (m !== 1) entry.mass_scale = m;
      if ($(`move-${seg}`).checked) entry.com_fraction = Number($(`com-${seg}`).value);
      if (l !== 1) entry.length_scale = l;
      if (Object.keys(entry).length) segments[`${side}_${seg}`] = entry;
    }
  }
  const p = { table: $("table").value, inertia: $("inertia").checked, segments };
  const am = Number($("am-mass").value);
  if (am > 0) {
    p.added_masses = sides.map((side) => ({ segment: `${side}_${$("am-segment").value}`, mass_kg: am,
      position_fraction: Number($("am-pos").value) }));
  }
  return p;
}

function seriesOf(doc, name, variant) {
  const out = [];
  for (const side of ["left", "right"]) {
    const s = doc.sides[side];
    if (!s || !s.cycle_mean || !s.cycle_mean.n_cycles) continue;
    out.push(variant
      ? { name, side, mean: s.cycle_mean.moments_nm_per_kg, sd: null, band: false, dash: "dash",
          color: side === "left" ? "#8c1010" : "#0b3f73", group: `v${side}` }
      : { name, side, mean: s.cycle_mean.moments_nm_per_kg, sd: s.cycle_sd.moments_nm_per_kg, group: `o${side}` });
  }
  return out;
}

async function draw(variantDoc, label) {
  const footOff = {};
  for (const side of ["left", "right"]) {
    const m = original.sides[side] && original.sides[side].cycle_mean;
    if (m && m.foot_off_pct != null) footOff[side] = m.foot_off_pct;
  }
  const series = seriesOf(original, "original", false);
  if (variantDoc) series.push(...seriesOf(variantDoc, label || "variant", true));
  await cycleGrid($("plots"), "moments", series, { footOff, filename: `whatif-${trialId}` });
  $("plots").dataset.ready = variantDoc ? "variant" : "original";
}

async function showVariant(variantId, label) {
  const doc = await api(`/api/v1/variants/${variantId}/result`);
  await draw(doc, label);
}

async function previous() {
  const list = await api(`/api/v1/trials/${trialId}/variants`);
  $("previous").replaceChildren(...(list.length ? list.map((v) => el("li", {},
    el("button", { type: "button", class: "secondary", text: v.label || `variant ${v.id}`,
      onclick: () => showVariant(v.id, v.label).catch((e) => showError("error", e)) }),
    " ", el("span", { class: "muted", text: `${jobText(v.job)} · ${JSON.stringify(v.params)}` }))) : [el("li", { class: "muted", text: "none yet" })]));
}

$("controls").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  showError("error", null);
  const btn = $("run");
  btn.disabled = true;
  const t0 = performance.now();
  try {
    const label = $("label").value.trim() || null;
    const q = await api(`/api/v1/trials/${trialId}/variants`, { method: "POST", json: { params: params(), label } });
    const job = await waitJob(q.job_id, (j) => { $("status").textContent = `Variant ${jobText(j)}…`; }, { intervalMs: 250 });
    if (job.status === "failed") throw new Error(`The variant failed: ${job.error_message || job.error_code}`);
    await showVariant(q.variant_id, label);
    $("status").textContent = `Variant shown (${((performance.now() - t0) / 1000).toFixed(1)} s).`;
    previous();
  } catch (e) {
    showError("error", e);
    $("status").textContent = "";
  } finally {
    btn.disabled = false;
  }
});
$("reset").addEventListener("click", () => { $("controls").reset(); for (const s of SEGMENTS) $(`com-${s}`).disabled = true; draw(null); });

(async () => {
  if (!trialId) { showError("error", new Error("No trial given: open What-if from the dashboard.")); return; }
  try {
    const trial = await api(`/api/v1/trials/${trialId}`);
    $("title").textContent = `What-if: ${trial.original_name}`;
    original = await api(`/api/v1/trials/${trialId}/result`);
    await draw(null);
    await previous();
  } catch (e) { showError("error", e); }
})();
