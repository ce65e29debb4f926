import { api, el, header, qs, showError } from "./api.js";
import { cycleGrid } from "./grid.js";
import { listTrials } from "./trials.js";

header("compare");
const $ = (id) => document.getElementById(id);
const KIND = { moments_nm_per_kg: "moments", angles_deg: "angles", powers_w_per_kg: "powers" };
let sessions = [];
let trials = [];

async function loadChoices() {
  const subjects = await api("/api/v1/subjects");
  sessions = [];
  trials = [];
  for (const s of subjects) {
    for (const sess of await api(`/api/v1/subjects/${s.id}/sessions`)) {
      sessions.push({ id: sess.id, text: `${s.name} · ${sess.label}` });
      for (const t of await listTrials(sess.id)) {
        if (t.kind === "walking") trials.push({ id: t.id, text: `${s.name} · ${sess.label} · ${t.original_name}` });
      }
    }
  }
}

function fillSelects() {
  const mode = document.querySelector('input[name="mode"]:checked').value;
  const items = mode === "sessions" ? sessions : trials;
  for (const id of ["a", "b"]) {
    $(id).replaceChildren(...items.map((x) => el("option", { value: String(x.id), text: x.text })));
  }
  if (items.length > 1) $("b").value = String(items[1].id);
  const a = qs(mode === "sessions" ? "a" : "ta"), b = qs(mode === "sessions" ? "b" : "tb");
  if (a) $("a").value = a;
  if (b) $("b").value = b;
}

function toRows(bySide, joint, key, planes) {
  return bySide[joint] ? bySide[joint][planes[0]][key].map((_, i) => planes.map((p) => bySide[joint][p][key][i])) : null;
}

async function run() {
  showError("error", null);
  const mode = document.querySelector('input[name="mode"]:checked').value;
  const a = $("a").value, b = $("b").value;
  if (!a || !b) { showError("error", new Error(`Choose two ${mode} (there must be analysed ones).`)); return; }
  const quantity = $("quantity").value, side = $("side").value;
  const q = mode === "sessions" ? `session_a=${a}&session_b=${b}` : `trial_a=${a}&trial_b=${b}`;
  try {
    const cmp = await api(`/api/v1/compare?${q}&quantity=${quantity}`);
    const bySide = cmp.sides[side];
    const planes = cmp.planes;
    const series = [];
    const collect = (key) => Object.fromEntries(["hip", "knee", "ankle"].map((j) => [j, toRows(bySide, j, key, planes)]));
    series.push({ name: `A ${cmp.a.label}`, side, mean: collect("a_mean"), sd: collect("a_sd"), group: "A" });
    series.push({ name: `B ${cmp.b.label}`, side, mean: collect("b_mean"), sd: collect("b_sd"), dash: "dash",
      color: side === "left" ? "#8c1010" : "#0b3f73", band: side === "left" ? "rgba(140,16,16,0.10)" : "rgba(11,63,115,0.10)", group: "B" });
    if ($("show-diff").checked) series.push({ name: "B − A", side, mean: collect("difference"), sd: null, band: false, dash: "dot", color: "#333", group: "D" });
    const footOff = { [side]: cmp.a.foot_off_pct[side] };
    await cycleGrid($("plots"), KIND[quantity], series, { footOff, filename: `compare-${a}-${b}` });
    $("plots").dataset.ready = "1";
    const none = ["a", "b"].filter((k) => !cmp[k].n_cycles[side]).map((k) => cmp[k].label);
    if (none.length) {
      showError("error", new Error(`No complete ${side} gait cycle ${quantity === "angles_deg" ? "" : "with valid moments throughout "}in ${none.join(" and ")}, so nothing can be drawn for it. `
        + (quantity === "angles_deg" ? "" : "Moments and powers are compared only over cycles in which the foot was on one plate alone during stance.")));
    }
    $("summary").textContent = `A: ${cmp.a.label} (${cmp.a.n_cycles[side]} ${side} cycles) · B: ${cmp.b.label} (${cmp.b.n_cycles[side]} ${side} cycles) · difference = B − A.`;
  } catch (e) {
    showError("error", e);
  }
}

document.querySelectorAll('input[name="mode"]').forEach((r) => r.addEventListener("change", fillSelects));
$("pick").addEventListener("submit", (ev) => { ev.preventDefault(); run(); });
for (const id of ["quantity", "side", "show-diff"]) $(id).addEventListener("change", () => { if ($("plots").dataset.ready) run(); });

(async () => {
  try {
    await loadChoices();
    if (qs("ta")) document.getElementById("mode-trials").checked = true;
    fillSelects();
    if ((qs("a") && qs("b")) || (qs("ta") && qs("tb"))) run();
  } catch (e) { showError("error", e); }
})();
