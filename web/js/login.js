import { api, qs, showError } from "./api.js";

const form = document.getElementById("login");
form.addEventListener("submit", async (ev) => {
  ev.preventDefault();
  showError("error", null);
  const email = form.email.value.trim(), password = form.password.value;
  if (!email || !password) { showError("error", new Error("Please enter your email and password.")); return; }
  const btn = document.getElementById("submit");
  btn.disabled = true;
  try {
    await api("/api/v1/auth/session", { method: "POST", json: { email, password }, redirect401: false });
    const next = qs("next");
    location.assign(next && next.startsWith("/ui/") ? next : "/ui/");
  } catch (e) {
    showError("error", e.status === 401 ? new Error("Wrong email or password.") : e);
    btn.disabled = false;
    form.password.focus();
  }
});
