// haptwin study page: studies, participants, trials with downloads, NASA-TLX, report.
"use strict";
let studyId = null, tlxFor = null, subscales = [], studyTrialsPerCondition = 1;

const cell = (text) => { const td = document.createElement("td"); td.textContent = text ?? "–"; return td; };
const num = (v, d = 3) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));
const plural = (n, one, many = one + "s") => `${n} ${n === 1 ? one : many}`;
let live = null;  // the newest /api/state: the control process's own trial state

async function loadStudies(select) {
  const studies = await api("GET", "/studies");
  const sel = $("study");
  sel.innerHTML = "";
  for (const s of studies) {
    const o = document.createElement("option");
    o.value = s.id; o.textContent = `${s.name} (${s.trials_per_condition}/condition)`;
    sel.appendChild(o);
  }
  if (select !== undefined) sel.value = select;
  studyId = sel.value ? +sel.value : null;
  const chosen = studies.find((s) => s.id === studyId);
  studyTrialsPerCondition = chosen ? chosen.trials_per_condition : 1;
  await refresh();
}

async function refresh() {
  if (studyId === null) { $("study_info").textContent = "no study yet: create one"; return; }
  const [people, trials] = await Promise.all([
    api("GET", `/studies/${studyId}/participants`), api("GET", `/studies/${studyId}/trials`),
  ]);
  const codes = Object.fromEntries(people.map((p) => [p.id, p.code]));
  const body = document.querySelector("#participants tbody");
  body.innerHTML = "";
  for (const p of people) {
    const mine = trials.filter((t) => t.participant_id === p.id);
    const done = mine.filter((t) => t.status === "completed").length;
    const slots = new Set(mine.map((t) => t.position)).size;
    const total = p.condition_order.length * (studyTrialsPerCondition || 1);
    const tr = document.createElement("tr");
    tr.dataset.code = p.code;
    [p.code, p.age, p.gender, p.handedness, p.condition_order.join(" → "), `${done}/${total}`,
     p.tlx_due.map((c) => `${c} block`).join(", ") || "–"].forEach((v) => tr.appendChild(cell(v)));
    const td = document.createElement("td");
    const next = document.createElement("button");
    next.textContent = "run next trial"; next.className = "next";
    next.onclick = () => api("POST", `/participants/${p.id}/next-trial`, { autopilot: $("autopilot").checked }).then(refresh, () => {});
    next.disabled = latched() || running(trials);
    next.title = latched() ? "the arms are stopped: reset on the console first" : running(trials) ? "a trial is running" : "";
    td.appendChild(next);
    const bar = document.createElement("progress");
    Object.assign(bar, { max: total, value: done, title: `${done} of ${total} trials completed` });
    td.prepend(bar);
    for (const c of p.tlx_due) {
      const b = document.createElement("button");
      b.textContent = `TLX: ${c} block`; b.className = "tlx-open"; b.dataset.condition = c;
      b.onclick = () => openTlx(p, c);
      td.appendChild(b);
    }
    tr.appendChild(td);
    body.appendChild(tr);
  }
  const tbody = document.querySelector("#trials tbody");
  tbody.innerHTML = "";
  for (const t of trials) {
    const tr = document.createElement("tr");
    const m = t.measures || {};
    [t.id, t.control_trial_id, codes[t.participant_id], t.position + 1, t.condition, t.repetition, t.attempt].forEach((v) => tr.appendChild(cell(v)));
    const shown = liveStatus(t);
    const st = cell(shown); st.className = `status-${shown.split(" ")[0]}`; tr.appendChild(st);
    tr.appendChild(cell(t.reason || ""));
    tr.appendChild(cell(num(m.time_s && m.time_s.all, 2)));
    tr.appendChild(cell(num(m.torque_error_nm && m.torque_error_nm.all)));
    tr.appendChild(cell(num(m.energy_j && m.energy_j.all)));
    const files = document.createElement("td");
    for (const kind of Object.keys(t.files || {})) {
      const a = document.createElement("a");
      a.href = `/api/study-trials/${t.id}/files/${kind}`; a.textContent = kind; a.style.marginRight = "6px";
      files.appendChild(a);
    }
    // Replay: the command, not a link. Rerun's web viewer (rerun --serve-web) is its own
    // server, with HTTP and gRPC ports that ask for no token; the console does not start
    // one for a participant's recording.
    if (t.files && t.files.rrd) {
      const cmd = document.createElement("code");
      cmd.textContent = `rerun ${t.files.rrd}`;
      cmd.title = `replay this trial in the Rerun viewer; in a browser, offline: rerun --serve-web --bind 127.0.0.1 ${t.files.rrd}`;
      files.appendChild(cmd);
    }
    if (["pending", "failed"].includes(t.files_status)) {  // being finalised, or it failed
      const state = document.createElement("span");
      state.textContent = `files ${t.files_status}`; state.className = `files-${t.files_status}`;
      files.appendChild(state);
    }
    if (["armed", "running"].includes(t.status)) {
      const stop = document.createElement("button");
      stop.textContent = "abort"; stop.className = "abort";
      stop.onclick = () => abortTrial(t);
      files.appendChild(stop);
    }
    tr.appendChild(files);
    tbody.appendChild(tr);
  }
  const completed = trials.filter((t) => t.status === "completed").length;
  $("study_info").textContent = `${plural(people.length, "participant")} · ${plural(completed, "completed trial")}`;
}

function openTlx(person, condition) {
  tlxFor = { id: person.id, condition };
  $("tlx_who").textContent = person.code;
  $("tlx_condition").textContent = condition;
  const form = $("tlx_form");
  form.innerHTML = "";
  for (const s of subscales) {
    const label = document.createElement("label");
    label.title = s.question;
    const name = document.createElement("span"); name.textContent = s.title;
    const input = document.createElement("input");
    Object.assign(input, { type: "range", min: 0, max: 20, step: 1, value: 10, name: s.key });
    input.classList.add("untouched");  // no answer until the participant moves it
    const out = document.createElement("output"); out.textContent = "–";
    input.oninput = () => { input.classList.remove("untouched"); out.textContent = String(input.value * 5); };
    input.onchange = input.oninput;
    label.append(name, input, out);
    const ends = document.createElement("div"); ends.className = "ends";
    const lo = s.key === "performance" ? "perfect" : "very low", hi = s.key === "performance" ? "failure" : "very high";
    ends.innerHTML = `<span>${s.question}</span><span><i>${lo}</i><i>${hi}</i></span><span></span>`;
    form.append(label, ends);
  }
  $("tlx_panel").hidden = false;
}

$("tlx_submit").onclick = async () => {
  if (!tlxFor) return;
  const untouched = [...$("tlx_form").querySelectorAll("input.untouched")].map((i) => i.name);
  if (untouched.length) { say(`TLX form not saved: answer every scale first (${untouched.join(", ")} not set)`); return; }
  const body = { condition: tlxFor.condition };
  for (const input of $("tlx_form").querySelectorAll("input")) body[input.name] = input.value * 5;
  await api("POST", `/participants/${tlxFor.id}/tlx`, body).then(() => { $("tlx_panel").hidden = true; tlxFor = null; return refresh(); }, () => {});
};
$("tlx_cancel").onclick = () => { $("tlx_panel").hidden = true; tlxFor = null; };
$("study").onchange = () => loadStudies(+$("study").value);
$("st_create").onclick = () => api("POST", "/studies", { name: $("st_name").value, seed: +$("st_seed").value, trials_per_condition: +$("st_trials").value })
  .then((s) => loadStudies(s.id), () => {});
$("p_add").onclick = () => {
  if (studyId === null) { say("Add participant: create a study first"); return; }
  const body = { code: $("p_code").value };
  if ($("p_age").value) body.age = +$("p_age").value;
  if ($("p_gender").value) body.gender = $("p_gender").value;
  if ($("p_hand").value) body.handedness = $("p_hand").value;
  api("POST", `/studies/${studyId}/participants`, body).then(() => { $("p_code").value = ""; return refresh(); }, () => {});
};
$("report").onclick = () => {
  if (studyId === null) return;
  $("report_link").textContent = "analysing…";
  api("POST", `/studies/${studyId}/report`).then((r) => {
    $("report_link").href = r.url; $("report_link").textContent = `open report (${r.completed_trials} ${r.completed_trials === 1 ? "trial" : "trials"})`;
  }, () => { $("report_link").textContent = ""; });
};
$("estop").onclick = () => api("POST", "/estop").then(() => say("E-STOP sent: the console shows when it took effect", "info"), (err) => say(`E-STOP NOT CONFIRMED (${err.message}): use the hardware stop`));

function latched() {
  return !!live && live.faults && [...live.faults.master, ...live.faults.slave].length > 0;
}
function running(trials) { return trials.some((t) => ["armed", "running"].includes(t.status)); }

// A study trial's status, live from the control process while it is the current trial.
function liveStatus(t) {
  if (!live || !["armed", "running"].includes(t.status) || t.control_trial_id !== live.trial_id) return t.status;
  return live.trial_state === "running" ? "running" : live.trial_state === "armed" ? "armed (waiting for the peg to leave the start hole)" : live.trial_state;
}

async function abortTrial(t) {
  await api("POST", `/study-trials/${t.id}/abort`, { reason: "aborted from the study page" }).catch(() => {});
  refresh();
}

async function liveState() {
  try {
    live = await api("GET", "/state", undefined, { quiet: true });
    const faults = [...new Set([...live.faults.master, ...live.faults.slave])];
    $("live").textContent = faults.length ? `STOPPED (${faults.join(", ")}): reset on the console`
      : `console trial ${live.trial_id || "–"}: ${live.trial_state}`;
    $("live").className = "badge " + (faults.length ? "bad" : "ok");
    $("estop").classList.toggle("latched", faults.includes("estop"));
  } catch (e) { live = null; $("live").textContent = "console: unreachable"; $("live").className = "badge bad"; }
}

async function recorderBadge() {
  try {
    const r = await api("GET", "/recorder");
    $("recorder").textContent = r.recording ? `recording console trial ${r.trial_id}: ${r.synced_rows} rows` : "recorder: idle";
    $("recorder").className = "badge " + (r.lost_rows ? "bad" : "ok");
  } catch (e) { $("recorder").textContent = "recorder: off"; }
}

(async () => {
  subscales = await api("GET", "/tlx/subscales");
  await loadStudies();
  setInterval(() => { liveState().then(() => refresh()).catch(() => {}); recorderBadge(); }, 2000);
  liveState();
  recorderBadge();
})();
