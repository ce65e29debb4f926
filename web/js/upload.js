import { api, el, header, qs, showError, upload, waitJob } from "./api.js";
import { anthropometrics, parseC3DParameters } from "./c3dparams.js";
import { jobText } from "./trials.js";

header("upload");
const $ = (id) => document.getElementById(id);
const FIELDS = ["mass_kg", "height_m", "leg_length_left_m", "leg_length_right_m", "knee_width_left_m",
  "knee_width_right_m", "ankle_width_left_m", "ankle_width_right_m"];
const files = []; // {file, row, up, job, status, anthro}
const touched = new Set();
let subjects = [];

for (const f of FIELDS) $(f).addEventListener("input", () => touched.add(f));

function toggleNew() {
  const newSubject = $("subject").value === "new";
  $("subject-name-label").hidden = !newSubject;
  $("condition-label").hidden = $("session").value !== "new";
}

async function loadSessions(subjectId, selectId) {
  const sel = $("session");
  sel.replaceChildren(el("option", { value: "new", text: "New session…" }));
  if (subjectId !== "new") {
    const sessions = await api(`/api/v1/subjects/${subjectId}/sessions`);
    for (const s of sessions) sel.append(el("option", { value: String(s.id), text: s.label }));
    if (selectId) sel.value = String(selectId);
    else if (sessions.length) sel.value = String(sessions[sessions.length - 1].id);
  }
  toggleNew();
}

function fillFromSubject(id) {
  const s = subjects.find((x) => String(x.id) === String(id));
  if (!s) return;
  for (const f of FIELDS) if (!touched.has(f) && s[f] != null) $(f).value = s[f];
}

async function init() {
  try {
    subjects = await api("/api/v1/subjects");
    for (const s of subjects) $("subject").append(el("option", { value: String(s.id), text: s.name }));
    const sid = qs("session");
    if (sid) {
      const sess = await api(`/api/v1/sessions/${sid}`);
      $("subject").value = String(sess.subject_id);
      await loadSessions(sess.subject_id, sess.id);
      fillFromSubject(sess.subject_id);
    } else if (subjects.length) {
      $("subject").value = String(subjects[subjects.length - 1].id);
      await loadSessions($("subject").value);
      fillFromSubject($("subject").value);
    }
    toggleNew();
  } catch (e) { showError("error", e); }
}

$("subject").addEventListener("change", async () => {
  try { await loadSessions($("subject").value); fillFromSubject($("subject").value); } catch (e) { showError("error", e); }
});
$("session").addEventListener("change", toggleNew);

async function readParams(file) {
  const head = new DataView(await file.slice(0, 512).arrayBuffer());
  const start = (head.getUint8(0) - 1) * 512;
  const first = new DataView(await file.slice(start, start + 512).arrayBuffer());
  const blocks = Math.max(1, first.getUint8(2));
  return parseC3DParameters(await file.slice(0, start + 512 * blocks).arrayBuffer());
}

function applyAnthro(values, name) {
  const filled = [];
  for (const f of FIELDS) {
    if (values[f] == null || touched.has(f)) continue;
    $(f).value = values[f];
    $(f).dataset.fromFile = "1";
    filled.push(f);
  }
  if (filled.length) $("anthro-source").textContent = `Pre-filled from ${name} (edit any value before uploading).`;
}

function addFiles(list) {
  for (const file of list) {
    if (!/\.c3d$/i.test(file.name)) { showError("error", new Error(`${file.name} is not a .c3d file.`)); continue; }
    const up = el("progress", { max: "1", value: "0", "aria-label": `Upload of ${file.name}` });
    const job = el("progress", { max: "1", value: "0", "aria-label": `Analysis of ${file.name}` });
    const status = el("div", { class: "muted", text: "ready", "aria-live": "polite" });
    const remove = el("button", { type: "button", class: "secondary", text: "Remove", "aria-label": `Remove ${file.name}` });
    const row = el("tr", {}, el("td", { text: `${file.name} (${(file.size / 1e6).toFixed(1)} MB)` }),
      el("td", {}, up), el("td", {}, job, status), el("td", {}, remove));
    const item = { file, row, up, job, status };
    remove.addEventListener("click", () => { files.splice(files.indexOf(item), 1); row.remove(); });
    files.push(item);
    $("file-rows").append(row);
    readParams(file).then((groups) => {
      item.anthro = anthropometrics(groups);
      applyAnthro(item.anthro, file.name);
    }).catch((e) => { status.textContent = `could not read parameters: ${e.message}`; });
  }
  $("file-table").hidden = files.length === 0;
}

const drop = $("drop");
drop.addEventListener("click", () => $("files").click());
drop.addEventListener("keydown", (ev) => { if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); $("files").click(); } });
drop.addEventListener("dragover", (ev) => { ev.preventDefault(); drop.classList.add("over"); });
drop.addEventListener("dragleave", () => drop.classList.remove("over"));
drop.addEventListener("drop", (ev) => { ev.preventDefault(); drop.classList.remove("over"); addFiles(ev.dataTransfer.files); });
$("files").addEventListener("change", (ev) => { addFiles(ev.target.files); ev.target.value = ""; });

function anthroBody() {
  const body = {};
  for (const f of FIELDS) {
    const v = $(f).value.trim();
    if (v !== "") body[f] = Number(v);
  }
  return body;
}

async function ensureSession() {
  const values = anthroBody();
  if (!(values.mass_kg > 0) || !(values.height_m > 0)) throw new Error("Please enter the body mass (kg) and height (m).");
  let subjectId = $("subject").value;
  if (subjectId === "new") {
    const name = $("subject-name").value.trim();
    if (!name) throw new Error("Please give the new subject a name or code.");
    const s = await api("/api/v1/subjects", { method: "POST", json: { name, ...values } });
    subjectId = String(s.id);
  } else {
    await api(`/api/v1/subjects/${subjectId}`, { method: "PATCH", json: values });
  }
  let sessionId = $("session").value;
  if (sessionId === "new") {
    const label = $("condition").value.trim();
    if (!label) throw new Error("Please enter a condition label for the new session.");
    const s = await api(`/api/v1/subjects/${subjectId}/sessions`, { method: "POST", json: { label } });
    sessionId = String(s.id);
  }
  return sessionId;
}

$("upload").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  showError("error", null);
  if (!files.length) { showError("error", new Error("Add at least one C3D file.")); return; }
  const go = $("go");
  go.disabled = true;
  try {
    const sessionId = await ensureSession();
    const staticFile = $("static").files[0];
    let done = 0;
    for (const item of files) {
      if (item.trialId) continue;
      item.status.textContent = "uploading";
      const form = new FormData();
      form.append("file", item.file, item.file.name);
      if (staticFile) form.append("static", staticFile, staticFile.name);
      try {
        const res = await upload(`/api/v1/sessions/${sessionId}/trials`, form, (p) => { item.up.value = p; });
        item.trialId = res.trial_id;
        if (res.job_id == null) { item.status.textContent = "stored (no analysis)"; continue; }
        const job = await waitJob(res.job_id, (j) => {
          item.job.value = j.status === "done" ? 1 : j.progress || 0;
          item.status.textContent = jobText(j);
          item.status.className = `status ${j.status}`;
        });
        if (job.status === "done") {
          done += 1;
          item.status.replaceChildren(el("span", { class: "status done", text: "done · " }),
            el("a", { href: `/ui/trial?id=${res.trial_id}`, text: "open results" }));
        } else {
          item.status.replaceChildren(el("span", { class: "error", text: `failed: ${job.error_message || job.error_code}` }));
        }
      } catch (e) {
        item.status.replaceChildren(el("span", { class: "error", text: e.message }));
      }
    }
    $("overall").textContent = `${done} of ${files.length} trial(s) analysed.`;
  } catch (e) {
    showError("error", e);
  } finally {
    go.disabled = false;
  }
});

init();
