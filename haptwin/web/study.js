// haptwin study page: studies, participants, trials with downloads and replays, NASA-TLX,
// report. The tables are updated in place, row by row (keyed by id), so keyboard focus
// and a pointer on a button survive every refresh.
"use strict";
let studyId = null, tlxFor = null, subscales = [], studyTrialsPerCondition = 1;
let live = null;  // the newest /api/state: the control process's own trial state
let pendingRun = null;  // the trial the confirmation strip asks about
const NOT_GIVEN = "not given";

const num = (v, d = 3) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));
const plural = (n, one, many = one + "s") => `${n} ${n === 1 ? one : many}`;
const given = (v) => (v === null || v === undefined || v === "" ? NOT_GIVEN : String(v));

function setText(el, text) {
  const s = String(text ?? "–");
  if (el.textContent !== s) el.textContent = s;
}

// An action through the API; its earlier refusals go once it succeeds.
async function act(method, path, body) {
  const data = await api(method, path, body);
  dismissAction(actionName(method, path));
  return data;
}

// Rows of `tbody`, one per item, keyed by `key(item)`: a row is made once (`make`) and
// filled on every refresh (`fill`); only a row out of order moves and only a row whose
// item went is removed, so no element the user holds is replaced.
function syncRows(tbody, items, key, make, fill) {
  const old = new Map([...tbody.rows].map((tr) => [tr.dataset.key, tr]));
  let at = tbody.firstElementChild;
  for (const item of items) {
    const k = String(key(item));
    let tr = old.get(k);
    if (tr) old.delete(k);
    else { tr = make(item); tr.dataset.key = k; }
    tr.item = item;
    fill(tr, item);
    if (tr === at) at = at.nextElementSibling;
    else tbody.insertBefore(tr, at);
  }
  for (const tr of old.values()) tr.remove();
}

function makeRow(cells) {
  const tr = document.createElement("tr");
  for (let i = 0; i < cells; i++) tr.appendChild(document.createElement("td"));
  return tr;
}

function button(text, className, onclick) {
  const b = document.createElement("button");
  b.textContent = text; b.className = className; b.onclick = onclick;
  return b;
}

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

// The participant's next trial, as the server picks it (`StudyService.next_trial`): the
// first slot without a completed attempt; a new attempt of it if its last was aborted.
function nextOf(mine) {
  const slots = new Map();
  for (const t of mine) {
    if (!slots.has(t.position)) slots.set(t.position, []);
    slots.get(t.position).push(t);
  }
  for (const position of [...slots.keys()].sort((a, b) => a - b)) {
    const attempts = slots.get(position).sort((a, b) => a.attempt - b.attempt);
    if (attempts.some((t) => t.status === "completed")) continue;
    const last = attempts[attempts.length - 1];
    const attempt = last.status === "aborted" ? last.attempt + 1 : last.attempt;
    return { row: last, position, condition: last.condition, repetition: last.repetition, attempt };
  }
  return null;
}

const nextLabel = (n) => `run #${n.position + 1} · ${n.condition}${n.attempt > 1 ? ` (attempt ${n.attempt})` : ""}`;

let refreshing = null;
function refresh() {  // one at a time: a slow answer never overlaps the next poll
  if (!refreshing) refreshing = draw().finally(() => { refreshing = null; });
  return refreshing;
}

async function draw() {
  if (studyId === null) { $("study_info").textContent = "no study yet: create one"; return; }
  const shown = studyId;
  const [people, trials] = await Promise.all([
    api("GET", `/studies/${studyId}/participants`), api("GET", `/studies/${studyId}/trials`),
  ]);
  if (shown !== studyId) return;  // another study was chosen meanwhile
  const codes = Object.fromEntries(people.map((p) => [p.id, p.code]));
  const busy = running(trials), stopped = latched();
  const nextRows = new Set();
  syncRows(document.querySelector("#participants tbody"), people, (p) => p.id, makePersonRow, (tr, p) => {
    const mine = trials.filter((t) => t.participant_id === p.id);
    const next = nextOf(mine);
    if (next) nextRows.add(next.row.id);
    fillPersonRow(tr, p, mine, next, busy, stopped);
  });
  syncRows(document.querySelector("#trials tbody"), trials, (t) => t.id, makeTrialRow, (tr, t) => {
    fillTrialRow(tr, t, codes[t.participant_id], nextRows.has(t.id));
  });
  const completed = trials.filter((t) => t.status === "completed").length;
  setText($("study_info"), `${plural(people.length, "participant")} · ${plural(completed, "completed trial")}`);
}

function makePersonRow() {
  const tr = makeRow(8);
  const td = tr.cells[7];
  const bar = document.createElement("progress");
  const next = button("", "next", () => askToRun(tr.item.id));
  const tlx = document.createElement("span"); tlx.className = "tlx-buttons";
  td.append(bar, next, tlx);
  return tr;
}

function fillPersonRow(tr, p, mine, next, busy, stopped) {
  const done = mine.filter((t) => t.status === "completed").length;
  const total = p.condition_order.length * (studyTrialsPerCondition || 1);
  tr.dataset.code = p.code;
  [p.code, given(p.age), given(p.gender), given(p.handedness), p.condition_order.join(" → "),
   `${done}/${total}`, p.tlx_due.map((c) => `${c} block`).join(", ") || "–"]
    .forEach((v, i) => setText(tr.cells[i], v));
  const [bar, run, tlx] = tr.cells[7].children;
  if (bar.max !== total) bar.max = total;
  if (!bar.hasAttribute("value") || bar.value !== done) bar.value = done;  // none: "indeterminate"
  bar.title = `${done} of ${total} trials completed`;
  setText(run, next ? nextLabel(next) : "all trials done");
  run.disabled = !next || stopped || busy;
  run.title = !next ? `${p.code} has run every trial` : stopped ? "the arms are stopped: reset on the console first"
    : busy ? "a trial is running" : `start ${p.code}'s trial #${next.position + 1} (${next.condition}); asks first`;
  run.setAttribute("aria-label", next ? `${nextLabel(next)} for ${p.code}` : `${p.code}: all trials done`);
  const due = p.tlx_due.join(",");
  if (tlx.dataset.due !== due) {  // only when the blocks due change
    tlx.dataset.due = due;
    tlx.replaceChildren(...p.tlx_due.map((c) => {
      const b = button(`TLX: ${c} block`, "tlx-open", () => openTlx(tr.item, c));
      b.dataset.condition = c;
      return b;
    }));
  }
}

function makeTrialRow() {
  const tr = makeRow(13);
  const files = tr.cells[12];
  const links = document.createElement("span"); links.className = "files";
  const replay = button("replay", "replay", () => openReplay(tr.item));
  const cmd = document.createElement("code"); cmd.className = "cmd";
  const copy = button("copy", "copy", () => copyCommand(copy, cmd.dataset.command));
  const abort = button("abort", "abort", () => abortTrial(tr.item));
  const state = document.createElement("span");  // the files being finalised, or failed
  files.append(links, replay, cmd, copy, abort, state);
  return tr;
}

function fillTrialRow(tr, t, code, isNext) {
  const m = t.measures || {};
  [t.id, t.control_trial_id, code, t.position + 1, t.condition, t.repetition, t.attempt]
    .forEach((v, i) => setText(tr.cells[i], v));
  const shown = liveStatus(t);
  setText(tr.cells[7], shown);
  tr.cells[7].className = `status-${shown.split(" ")[0]}`;
  setText(tr.cells[8], t.reason || "");
  setText(tr.cells[9], num(m.time_s && m.time_s.all, 2));
  setText(tr.cells[10], num(m.torque_error_nm && m.torque_error_nm.all));
  setText(tr.cells[11], num(m.energy_j && m.energy_j.all));
  tr.classList.toggle("next", isNext);
  tr.title = isNext ? "the participant's next trial" : "";
  const [links, replay, cmd, copy, abort, state] = tr.cells[12].children;
  const pending = ["pending", "failed"].includes(t.files_status);
  state.hidden = !pending;
  setText(state, pending ? `files ${t.files_status}` : "");
  state.className = pending ? `files-${t.files_status}` : "";
  const kinds = Object.keys(t.files || {}).filter((k) => k !== "folder").join(",");
  if (links.dataset.kinds !== kinds) {
    links.dataset.kinds = kinds;
    links.replaceChildren(...(kinds ? kinds.split(",") : []).map((kind) => {
      const a = document.createElement("a");
      a.href = `/api/study-trials/${t.id}/files/${kind}`; a.textContent = kind;
      return a;
    }));
  }
  const rrd = t.files && t.files.rrd;
  replay.hidden = !rrd;
  replay.title = rrd ? `replay trial ${t.id} here, in Rerun's web viewer` : "";
  cmd.hidden = copy.hidden = !rrd;
  if (rrd && cmd.dataset.command !== `rerun ${rrd}`) {
    cmd.dataset.command = `rerun ${rrd}`;
    cmd.textContent = cmd.title = `rerun ${rrd}`;
    copy.title = "copy the command that replays it in the Rerun viewer";
  }
  abort.hidden = !abortable(t);
}

function abortable(t) {
  if (!["armed", "running"].includes(t.status)) return false;
  // The control process has ended it: the recorder is closing it, nothing to abort.
  return !(live && t.control_trial_id === live.trial_id && !["armed", "running"].includes(live.trial_state));
}

// -- the next trial: named on its button, confirmed before it runs --------------------------
function askToRun(participantId) {
  const tr = document.querySelector(`#participants tbody tr[data-key='${participantId}']`);
  const p = tr && tr.item;
  const mine = [...document.querySelectorAll("#trials tbody tr")].map((r) => r.item).filter((t) => t.participant_id === participantId);
  const next = p && nextOf(mine);
  if (!next) return;
  pendingRun = { participant: p, next, from: tr.cells[7].querySelector("button.next") };
  const who = $("autopilot").checked ? "the simulated operator drives the master" : "the participant drives the master";
  $("confirm_text").textContent = `Run ${p.code}'s trial #${next.position + 1} · ${next.condition} `
    + `(repetition ${next.repetition}, attempt ${next.attempt}) now? ${who}.`;
  $("confirm_run").hidden = false;
  $("confirm_yes").focus();
}

function closeConfirm() {
  const from = pendingRun && pendingRun.from;
  pendingRun = null;
  $("confirm_run").hidden = true;
  if (from && from.isConnected) from.focus();
}

$("confirm_no").onclick = closeConfirm;
$("confirm_run").onkeydown = (e) => { if (e.key === "Escape") closeConfirm(); };
$("confirm_yes").onclick = () => {
  if (!pendingRun) return;
  const { participant, next } = pendingRun;
  closeConfirm();
  // The slot confirmed: the server refuses if the participant's next trial is another now.
  act("POST", `/participants/${participant.id}/next-trial`, { autopilot: $("autopilot").checked, position: next.position })
    .then((t) => { say(`Started ${participant.code}'s trial #${t.position + 1} · ${t.condition} (trial ${t.id})`, "info"); return refresh(); }, () => {});
};

// -- replay in the page: Rerun's web viewer, served by the console ---------------------------
function openReplay(t) {
  const url = `/replay/study-trials/${t.id}`;
  $("replay_who").textContent = `${t.id} · ${t.condition}, repetition ${t.repetition}`;
  $("replay_tab").href = url;
  if ($("replay_frame").dataset.trial !== String(t.id)) {
    $("replay_frame").dataset.trial = t.id;
    $("replay_frame").src = url;
  }
  $("replay_panel").hidden = false;
  $("replay_panel").scrollIntoView({ block: "nearest" });
}

$("replay_close").onclick = () => {
  $("replay_panel").hidden = true;
  $("replay_frame").src = "about:blank";
  delete $("replay_frame").dataset.trial;
};

async function copyCommand(btn, text) {
  try {
    if (navigator.clipboard && window.isSecureContext) await navigator.clipboard.writeText(text);
    else {  // a plain-http lab address has no clipboard API
      const area = Object.assign(document.createElement("textarea"), { value: text });
      area.style.position = "fixed"; area.style.opacity = "0";
      document.body.appendChild(area); area.select();
      const ok = document.execCommand("copy");
      area.remove();
      if (!ok) throw new Error("the browser refused");
    }
    btn.textContent = "copied";
    setTimeout(() => { btn.textContent = "copy"; }, 1500);
  } catch (err) { say(`Copy failed (${err.message}): select the command and copy it by hand: ${text}`); }
}

// -- NASA-TLX -------------------------------------------------------------------------------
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
    input.setAttribute("aria-label", s.title);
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
  const who = $("tlx_who").textContent;
  await act("POST", `/participants/${tlxFor.id}/tlx`, body).then((r) => {
    $("tlx_panel").hidden = true; tlxFor = null;
    say(`TLX saved for ${who}, ${body.condition} block (raw TLX ${num(r.raw, 1)})`, "info");
    return refresh();
  }, () => {});
};
$("tlx_cancel").onclick = () => { $("tlx_panel").hidden = true; tlxFor = null; };

// -- studies and participants ---------------------------------------------------------------
$("study").onchange = () => loadStudies(+$("study").value);
$("st_create").onclick = () => act("POST", "/studies", { name: $("st_name").value, seed: +$("st_seed").value, trials_per_condition: +$("st_trials").value })
  .then((s) => { $("st_name").value = ""; say(`Study "${s.name}" created (seed ${s.seed}, ${s.trials_per_condition} per condition)`, "info"); return loadStudies(s.id); }, () => {});

// Each field: its value, "not given" when that was chosen, or `undefined` when unanswered.
const PERSON_FIELDS = [
  { key: "age", input: "p_age", none: "p_age_none", read: (v) => +v },
  { key: "gender", input: "p_gender", none: "p_gender_none", read: (v) => v.trim() },
  { key: "handedness", input: "p_hand", none: null, read: (v) => v },
];

function answer(f) {
  if (f.none && $(f.none).checked) return NOT_GIVEN;
  const raw = $(f.input).value;
  if (raw === "" || (f.key === "gender" && !raw.trim())) return undefined;
  return f.read(raw);
}

for (const f of PERSON_FIELDS) {
  const mark = () => $(f.input).removeAttribute("aria-invalid");
  $(f.input).addEventListener("input", mark);
  $(f.input).addEventListener("change", mark);
  if (f.none) $(f.none).onchange = () => { $(f.input).disabled = $(f.none).checked; if ($(f.none).checked) $(f.input).value = ""; mark(); };
}
$("p_code").addEventListener("input", () => $("p_code").removeAttribute("aria-invalid"));

function clearPersonForm() {
  $("p_code").value = "";
  for (const f of PERSON_FIELDS) {
    $(f.input).value = ""; $(f.input).disabled = false; $(f.input).removeAttribute("aria-invalid");
    if (f.none) $(f.none).checked = false;
  }
}

$("p_add").onclick = () => {
  if (studyId === null) { say("Add participant not saved: create a study first"); return; }
  const body = { code: $("p_code").value.trim() };
  const missing = [];
  if (!body.code) { missing.push("code"); $("p_code").setAttribute("aria-invalid", "true"); }
  for (const f of PERSON_FIELDS) {
    const v = answer(f);
    if (v === undefined) { missing.push(f.key); $(f.input).setAttribute("aria-invalid", "true"); }
    else if (v !== NOT_GIVEN) body[f.key] = v;
  }
  if (missing.length) {
    say(`Add participant not saved: ${missing.join(", ")} unanswered (enter a value or choose "not given")`);
    $(missing[0] === "code" ? "p_code" : PERSON_FIELDS.find((f) => f.key === missing[0]).input).focus();
    return;
  }
  act("POST", `/studies/${studyId}/participants`, body).then((p) => {
    clearPersonForm();  // nothing of this participant carries over to the next
    const saved = `Saved participant ${p.code}: age ${given(p.age)}, gender ${given(p.gender)}, `
      + `handedness ${given(p.handedness)}; conditions ${p.condition_order.join(" → ")}`;
    $("p_saved").textContent = saved;
    say(saved, "info");
    $("p_code").focus();
    return refresh();
  }, () => {});
};

$("report").onclick = () => {
  if (studyId === null) return;
  $("report_link").textContent = "analysing…";
  act("POST", `/studies/${studyId}/report`).then((r) => {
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
  if (live.trial_state === "running") return "running";
  if (live.trial_state === "armed") return "armed (waiting for the peg to leave the start hole)";
  return `${live.trial_state} (saving the recording)`;
}

async function abortTrial(t) {
  await act("POST", `/study-trials/${t.id}/abort`, { reason: "aborted from the study page" }).catch(() => {});
  refresh();
}

async function liveState() {
  try {
    live = await api("GET", "/state", undefined, { quiet: true });
    const faults = [...new Set([...live.faults.master, ...live.faults.slave])];
    setText($("live"), faults.length ? `STOPPED (${faults.join(", ")}): reset on the console`
      : `console trial ${live.trial_id || "–"}: ${live.trial_state}`);
    $("live").className = "badge " + (faults.length ? "bad" : "ok");
    $("estop").classList.toggle("latched", faults.includes("estop"));
  } catch (e) { live = null; setText($("live"), "console: unreachable"); $("live").className = "badge bad"; }
}

async function recorderBadge() {
  try {
    const r = await api("GET", "/recorder", undefined, { quiet: true });
    setText($("recorder"), r.recording ? `recording console trial ${r.trial_id}: ${r.synced_rows} rows` : "recorder: idle");
    $("recorder").className = "badge " + (r.lost_rows ? "bad" : "ok");
  } catch (e) { setText($("recorder"), "recorder: off"); }
}

(async () => {
  subscales = await api("GET", "/tlx/subscales");
  await loadStudies();
  setInterval(() => { liveState().then(() => refresh()).catch(() => {}); recorderBadge(); }, 2000);
  liveState();
  recorderBadge();
})();
