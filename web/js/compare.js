import { api, el, header, qs, showError } from "./api.js";
import { cycleGrid } from "./grid.js";
import { KINDS, addBehind, addShapes, corridorCredit, corridorTraces, spanShapes } from "./plots.js";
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

/** The "Normal corridor" choice (imported sets and the lab's controls), before the Compare button. */
async function normsSelect() {
  const sel = el("select", { id: "norms", name: "norms" }, el("option", { value: "", text: "none" }));
  for (const n of await api("/api/v1/norms")) {
    if (!n.n_corridors) continue;
    sel.append(el("option", { value: String(n.id), text: n.kind === "controls" ? `${n.name} (this lab)` : `${n.name}${n.speed ? " · " + n.speed : ""}` }));
  }
  if (qs("norms")) sel.value = qs("norms");
  const button = document.querySelector('#pick button[type="submit"]');
  button.before(el("label", { for: "norms" }, "Normal corridor ", sel));
  sel.addEventListener("change", () => { if ($("plots").dataset.ready) run(); });
  const credit = el("p", { id: "norms-credit", class: "muted" });
  const stats = el("div", { id: "stats-notes", "aria-live": "polite" });
  $("summary").after(credit, stats);
}

/** What the SPM test of one curve says, in a few words (shown in its panel). */
function spmNote(spm) {
  if (!spm) return null;
  if (spm.test === null) return spm.reason && spm.reason.startsWith("too few cycles") ? "too few cycles for a test" : `no test: ${spm.reason}`;
  if (!spm.clusters.length) return `SPM: no difference (α ${spm.alpha})`;
  const p = Math.min(...spm.clusters.map((c) => c.p));
  return `SPM: ${spm.clusters.length} cluster${spm.clusters.length > 1 ? "s" : ""}, p ${p < 0.001 ? "< 0.001" : "= " + p.toFixed(3)}`;
}

/** Grey corridor behind the curves, shaded SPM clusters and the test's note, per panel. */
async function overlay(divs, cmp, side, kind) {
  const planeNames = KINDS[kind].planes;
  const jobs = [];
  let legend = true;
  for (const div of divs) {
    const entry = cmp.sides[side][div.dataset.joint]?.[cmp.planes[planeNames.indexOf(div.dataset.plane)]];
    if (!entry) continue;
    if (entry.corridor) {
      jobs.push(addBehind(div, corridorTraces(entry.corridor.mean, entry.corridor.sd, { name: "normal ± 1 SD", showlegend: legend })));
      div.dataset.corridor = "1";
      legend = false;
    }
    const spm = entry.spm;
    div.dataset.spm = spm.test === null ? "too-few" : spm.clusters.length ? "clusters" : "none";
    jobs.push(addShapes(div, spanShapes(spm.clusters, { name: "spm-cluster" }), [spmNote(spm)]));
  }
  await Promise.all(jobs);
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
  const norms = $("norms") ? $("norms").value : "";
  try {
    const cmp = await api(`/api/v1/compare?${q}&quantity=${quantity}${norms ? `&norms=${encodeURIComponent(norms)}` : ""}`);
    const bySide = cmp.sides[side];
    const planes = cmp.planes;
    const series = [];
    const collect = (key) => Object.fromEntries(["hip", "knee", "ankle"].map((j) => [j, toRows(bySide, j, key, planes)]));
    series.push({ name: `A ${cmp.a.label}`, side, mean: collect("a_mean"), sd: collect("a_sd"), group: "A" });
    series.push({ name: `B ${cmp.b.label}`, side, mean: collect("b_mean"), sd: collect("b_sd"), dash: "dash",
      color: side === "left" ? "#8c1010" : "#0b3f73", band: side === "left" ? "rgba(140,16,16,0.10)" : "rgba(11,63,115,0.10)", group: "B" });
    if ($("show-diff").checked) series.push({ name: "B − A", side, mean: collect("difference"), sd: null, band: false, dash: "dot", color: "#333", group: "D" });
    const footOff = { [side]: cmp.a.foot_off_pct[side] };
    const divs = await cycleGrid($("plots"), KIND[quantity], series, { footOff, filename: `compare-${a}-${b}` });
    await overlay(divs, cmp, side, KIND[quantity]);
    $("norms-credit").textContent = corridorCredit(cmp.norms);
    statsNotes(cmp, side);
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

/** Plain words under the summary: what the shaded spans are, or why there is no test. */
function statsNotes(cmp, side) {
  const entries = Object.values(cmp.sides[side]).flatMap((planes) => Object.values(planes));
  const untested = entries.filter((e) => e.spm.test === null);
  const lines = [];
  if (untested.length === entries.length && entries.length) {
    const reason = untested[0].spm.reason || "";
    lines.push(reason.startsWith("too few cycles")
      ? `Too few cycles for a statistical test: ${cmp.a.n_cycles[side]} ${side} cycle(s) in A and ${cmp.b.n_cycles[side]} in B; at least 2 per condition are needed. The curves are shown without a test.`
      : `No statistical test: ${reason}`);
  } else if (entries.length) {
    const n = entries.filter((e) => e.spm.clusters.length).length;
    lines.push(`Shaded spans: where B differs from A (SPM two-sample t-test over the whole cycle, α ${cmp.statistics.alpha}); ${n} of ${entries.length} curves have one. Every cycle counts as an independent observation, and each curve is tested on its own (no correction across curves).`);
    if (untested.length) lines.push(`${untested.length} curve(s) have too few cycles for a test.`);
    const notes = new Set(entries.flatMap((e) => e.spm.notes || []).map((t) => t.split(":")[0]));
    for (const t of notes) lines.push(`Note: ${t}.`);
  }
  if (cmp.norms && entries.some((e) => e.corridor && !e.corridor.sign_established)) {
    lines.push("The sign convention of some corridors is not established (see the API's note); read them with care.");
  }
  $("stats-notes").replaceChildren(...lines.map((t) => el("p", { class: "notice", text: t })));
}

document.querySelectorAll('input[name="mode"]').forEach((r) => r.addEventListener("change", fillSelects));
$("pick").addEventListener("submit", (ev) => { ev.preventDefault(); run(); });
for (const id of ["quantity", "side", "show-diff"]) $(id).addEventListener("change", () => { if ($("plots").dataset.ready) run(); });

(async () => {
  try {
    await loadChoices();
    await normsSelect();
    if (qs("ta")) document.getElementById("mode-trials").checked = true;
    fillSelects();
    if ((qs("a") && qs("b")) || (qs("ta") && qs("tb"))) run();
  } catch (e) { showError("error", e); }
})();
