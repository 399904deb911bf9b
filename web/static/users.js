/* Users tab, for admins: the users, a new one, change a role, disable / enable, reset a password.
   An ES module with no build step; it uses the page's api() and say() (app.js, the REST calls with the CSRF
   header) and starts when app.js reports the login ("shore:login"). Every change goes through /api/auth/users. */
const $ = (id) => document.getElementById(id);
const ROLES = ["viewer", "operator", "admin"];
let started = false;

function start(me) {
  if (started || !me || me.role !== "admin") return;
  started = true;
  $("users-tab").hidden = false;
  $("user-create").addEventListener("submit", create);
  refresh();
}

function answer(text, bad) { window.say($("users-answer"), text, bad); }

async function refresh() {
  try { render(await window.api("GET", "/api/auth/users")); } catch (e) { answer(`users: ${e.message}`, true); }
}

function cell(tr, child) { const td = document.createElement("td"); if (child) td.append(child); tr.append(td); return td; }
function button(text, label, onClick) {
  const b = document.createElement("button"); b.type = "button"; b.className = "small"; b.textContent = text;
  b.setAttribute("aria-label", label); b.addEventListener("click", onClick); return b;
}

function render(users) {
  const body = $("users-table").querySelector("tbody");
  body.replaceChildren();
  for (const u of users) {
    const tr = document.createElement("tr");
    tr.dataset.user = u.username;
    tr.classList.toggle("disabled", u.disabled);
    cell(tr).textContent = u.username;
    const role = document.createElement("select");
    role.setAttribute("aria-label", `role of ${u.username}`);
    for (const r of ROLES) role.append(new Option(r, r, false, r === u.role));
    role.addEventListener("change", () => change(u.username, { role: role.value }, `${u.username} is now ${role.value}`));
    cell(tr, role);
    cell(tr).textContent = u.disabled ? "DISABLED" : "active";
    const actions = cell(tr);
    actions.append(button(u.disabled ? "Enable" : "Disable", `${u.disabled ? "enable" : "disable"} ${u.username}`,
      () => change(u.username, { disabled: !u.disabled }, `${u.username} ${u.disabled ? "enabled" : "disabled: sessions and API tokens ended"}`)));
    actions.append(button("Reset password", `reset the password of ${u.username}`, () => resetForm(actions, u.username)));
    body.append(tr);
  }
}

async function change(username, body, done) {
  try { await window.api("PATCH", `/api/auth/users/${encodeURIComponent(username)}`, body); answer(done); }
  catch (e) { answer(`${username}: ${e.message}`, true); }
  refresh(); // shows what the server holds, also after a refusal
}

function resetForm(where, username) {
  if (where.querySelector("form")) return;
  const form = document.createElement("form");
  form.className = "reset";
  const input = document.createElement("input");
  Object.assign(input, { type: "password", autocomplete: "new-password", required: true, placeholder: "new password" });
  input.setAttribute("aria-label", `new password for ${username}`);
  const set = document.createElement("button"); set.type = "submit"; set.className = "small go"; set.textContent = "Set";
  form.append(input, set);
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    try {
      await window.api("POST", `/api/auth/users/${encodeURIComponent(username)}/password`, { password: input.value });
      answer(`${username}: password set; their other sessions ended`); form.remove();
    } catch (e) { answer(`${username}: ${e.message}`, true); input.focus(); }
  });
  where.append(form); input.focus();
}

async function create(ev) {
  ev.preventDefault();
  const body = { username: $("new-user-name").value.trim(), password: $("new-user-pass").value, role: $("new-user-role").value };
  try {
    const u = await window.api("POST", "/api/auth/users", body);
    answer(`${u.username} created (${u.role})`);
    $("user-create").reset();
  } catch (e) { answer(`not created: ${e.message}`, true); }
  refresh();
}

if (window.shore && window.shore.me) start(window.shore.me);
document.addEventListener("shore:login", (ev) => start(ev.detail));
