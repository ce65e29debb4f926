import { api } from "./api.js";

export async function listTrials(sessionId) {
  return api(`/api/v1/sessions/${sessionId}/trials`);
}

const WORDS = { queued: "waiting in the queue", running: "being analysed", done: "done", failed: "failed" };

/** A job's status in plain words (with progress when running). */
export function jobText(job) {
  if (!job) return "no analysis";
  let s = WORDS[job.status] || job.status;
  if (job.status === "running" && typeof job.progress === "number") s += ` (${Math.round(job.progress * 100)} %)`;
  return s;
}
