import { api, el, header, showError } from "./api.js";
import { jobText, listTrials } from "./trials.js";

header("dashboard");
const box = document.getElementById("subjects");
const live = document.getElementById("live");
let timer = null;

function trialRow(t) {
  const job = t.job || null;
  const status = job ? job.status : "—";
  const cells = [
    el("td", {}, el("span", { text: t.original_name || `trial ${t.id}` }),
      el("div", { class: "muted", text: t.kind === "static" ? "static trial" : "walking" })),
    el("td", {}, el("span", { class: `status ${status}`, "data-status": status, text: jobText(job) }),
      job && job.status === "failed" && job.error_message ? el("div", { class: "error", text: job.error_message }) : null),
    el("td", {}, t.kind === "static" ? null : el("span", { class: "row" },
      el("a", { href: `/ui/trial?id=${t.id}`, text: "Results" }),
      el("a", { href: `/ui/whatif?id=${t.id}`, text: "What-if" }))),
  ];
  return el("tr", { "data-trial": t.id }, ...cells);
}

async function sessionBlock(s) {
  const trials = await listTrials(s.id);
  const body = el("tbody", {}, ...trials.map(trialRow));
  const table = trials.length
    ? el("table", {}, el("caption", { class: "muted", style: "text-align:left", text: `Trials of “${s.label}”` }),
        el("thead", {}, el("tr", {}, el("th", { scope: "col", text: "File" }), el("th", { scope: "col", text: "Job" }),
          el("th", { scope: "col", text: "Open" }))), body)
    : el("p", { class: "muted", text: "No trials yet." });
  const busy = trials.some((t) => t.job && (t.job.status === "queued" || t.job.status === "running"));
  return { busy, node: el("div", { class: "card", "data-session": s.id },
    el("div", { class: "row" }, el("strong", { text: `Session: ${s.label}` }),
      s.date ? el("span", { class: "muted", text: s.date }) : null,
      el("a", { href: `/ui/upload?session=${s.id}`, text: "Upload C3D into this session" }),
      el("a", { href: `/ui/compare?a=${s.id}`, text: "Compare…" })),
    table) };
}

function newSessionForm(subject) {
  const id = `nsess-${subject.id}`;
  const form = el("form", { class: "row" },
    el("label", { for: id, text: "New session / condition label" }),
    el("input", { id, name: "label", required: true, maxlength: "200", placeholder: "e.g. 4 kg left shank" }),
    el("button", { type: "submit", class: "secondary", text: "Add session" }));
  form.querySelector("label").append(form.querySelector("input"));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    try {
      await api(`/api/v1/subjects/${subject.id}/sessions`, { method: "POST", json: { label: form.elements["label"].value.trim() } });
      await render();
    } catch (e) { showError("error", e); }
  });
  return form;
}

async function render() {
  clearTimeout(timer);
  try {
    const subjects = await api("/api/v1/subjects");
    const nodes = [];
    let busy = false;
    for (const subj of subjects) {
      const sessions = await api(`/api/v1/subjects/${subj.id}/sessions`);
      const blocks = await Promise.all(sessions.map(sessionBlock));
      busy = busy || blocks.some((b) => b.busy);
      nodes.push(el("section", { class: "card", "aria-label": `Subject ${subj.name}`, "data-subject": subj.id },
        el("h2", { text: subj.name }),
        el("p", { class: "muted", text: `${subj.mass_kg} kg · ${subj.height_m} m` }),
        ...blocks.map((b) => b.node), newSessionForm(subj)));
    }
    box.replaceChildren(...(nodes.length ? nodes : [el("p", { class: "muted", text: "No subjects yet: add one above." })]));
    live.textContent = busy ? "Jobs are running; this page updates by itself." : "";
    showError("error", null);
    if (busy) timer = setTimeout(render, 1500);
  } catch (e) {
    showError("error", e);
    timer = setTimeout(render, 5000);
  }
}

document.getElementById("new-subject").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const f = ev.target;
  try {
    await api("/api/v1/subjects", { method: "POST", json: {
      name: f.elements["name"].value.trim(), mass_kg: Number(f.elements["mass_kg"].value), height_m: Number(f.elements["height_m"].value) } });
    f.reset();
    await render();
  } catch (e) { showError("error", e); }
});

render();
