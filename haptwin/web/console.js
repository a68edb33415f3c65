// haptwin console: controls call the REST API; the telemetry stream feeds the status,
// the banners, the trial panel, the obstacle table and the plots.
"use strict";
const STALE_MS = 1500;  // no stream message for this long: what is shown is stale
const HEALTH_MS = 2000;

// What each latched fault means, for the STOPPED banner.
const FAULT_WORDS = {
  estop: "the E-STOP was pressed",
  non_finite: "a command or measurement was not a finite number",
  stale_packet: "the other arm's packets stopped arriving in time",
  overrun: "the control loop ran late (a tick missed its deadline), so it stopped the arms to be safe",
  server_lost: "the console server stopped answering the control process",
  arm_fault: "an arm reported an error",
  peer_fault: "the other arm stopped",
  startup: "the start-up or the align phase failed (an arm not ready in time, a refused path, or the master moved while the slave aligned to it); reset to align again",
  link_delay: "the link between the arms became slower than 20 ms one way under joint torque coupling without passivity; set a passivity mode or another condition, then reset",
  grasp_lost: "the Franka Hand dropped the peg (or stopped answering); the trial was aborted, its rows kept; grasp the peg again, then reset",
};

const live = {
  last: null, lastAt: 0, connected: false, health: null, healthOk: true,
  latched: [], estopPending: null, trialStart: null, trialSeen: null,
  stats: { messages: 0, frames: 0, since: performance.now() },
};
window.haptwinStats = live.stats;  // read by the browser tests
(function countFrames() { live.stats.frames += 1; requestAnimationFrame(countFrames); })();

function badge(id, text, kind) {
  const el = $(id);
  el.textContent = text;
  el.className = "badge " + (kind || "");
}

// -- the stream -------------------------------------------------------------------------
function show(state) {
  live.last = state;
  live.lastAt = performance.now();
  live.stats.messages += 1;
  if (live.healthOk) document.body.classList.remove("stale");  // stale while the server is unreachable
  if (state.t === undefined) { badge("control", state.control_alive ? "control: starting" : "control: DOWN", "bad"); return; }
  badge("control", state.control_alive ? "control: running" : "control: DOWN", state.control_alive ? "ok" : "bad");
  document.querySelectorAll("#condition button").forEach((b) => b.classList.toggle("active", b.dataset.c === state.condition));
  for (const k of ["real", "virtual"]) {
    if (document.activeElement !== $("w_" + k)) $("w_" + k).value = state.weights[k];
    $("w_" + k + "_v").textContent = state.weights[k].toFixed(2);
  }
  if (document.activeElement !== $("gain")) $("gain").value = state.fixture.gain;
  if (document.activeElement !== $("distance")) $("distance").value = state.fixture.distance;
  document.querySelectorAll("#driver button").forEach((b) => b.classList.toggle("active", (b.dataset.a === "true") === state.autopilot));
  $("t").textContent = state.t.toFixed(2);
  showFaults(state);
  if (state.saturation) showSaturation(state.saturation);
  showTrial(state);
  if (state.obstacles) showObstacles(state.obstacles);
  if (state.link) showLink(state.link);
  $("lateness").textContent = state.loop.lateness_us.toFixed(1);
  $("compute").textContent = state.loop.compute_us.toFixed(0);
  $("late").textContent = state.loop.late_ticks;
  $("missed").textContent = state.loop.missed_ticks;
  showLate(state.loop);
  plots.push(state);
}

// The slave's saturation (velocity, acceleration, contact force): its own badge, made here.
function showSaturation(sat) {
  if (!$("saturation")) $("faults").insertAdjacentHTML("afterend", ' <span id="saturation" class="badge"></span>');
  const on = sat.flags.length > 0;
  badge("saturation", on ? `slave saturated: ${sat.flags.join(", ")} (${sat.count} ticks)` : `saturation: ${sat.count} ticks`, on ? "warn" : "");
}

// Late ticks: in simulation (overrun "report") counted and shown, never latched; on real
// arms (or overrun "latch") a run of them latches the overrun stop instead.
function showLate(loop) {
  const n = loop.late_ticks, el = $("late_badge");
  el.hidden = !(n > 0);
  if (!n) return;
  const report = live.overrun !== "latch";
  el.textContent = `⚠ late ticks ${n}`;
  el.title = `the control loop started ${n} ticks more than 500 µs late (${loop.missed_ticks} deadlines missed). `
    + (report ? "Simulation (overrun: report): counted only, the arms are not stopped."
      : "Overrun: latch: a run of late ticks stops the arms.");
  el.setAttribute("aria-label", el.textContent + (report ? ", reported, not latched" : ""));
}

// What each receiving side measures of the link, and each port's passivity energies.
function showLink(link) {
  const side = (v, f) => `master ${f(v.master)} · slave ${f(v.slave)}`;
  const ms = (v) => `${v.toFixed(1)} ms`, pct = (v) => `${(100 * v).toFixed(1)} %`;
  const j = (v) => `${(Math.abs(v) < 5e-4 ? 0 : v).toFixed(3)} J`;  // no "-0.000"
  $("link_measured").textContent = `measured delay: ${side(link.delay_ms, ms)}; jitter: ${side(link.jitter_ms, ms)}; `
    + `loss: ${side(link.loss, pct)}; lowest observed energy: ${side(link.energy_observed_min_j, j)}; `
    + `dissipated: ${side(link.energy_dissipated_j, j)}`
    + (link.refused ? `; refused: ${side(link.refused, refusals)}` : "");
}

// A network link end's refused messages: the total, then each reason that counts any.
function refusals(byReason) {
  const counts = Object.entries(byReason).filter(([, n]) => n > 0);
  const total = counts.reduce((sum, [, n]) => sum + n, 0);
  return counts.length ? `${total} (${counts.map(([why, n]) => `${why} ${n}`).join(", ")})` : "0";
}

function showLinkSettings(settings) {
  if (!settings) {  // real arms: no simulated link to set, the network link's figures
    document.querySelectorAll("#link_panel label, #link_apply").forEach((e) => { e.style.display = "none"; });
    $("link_title").textContent = "Network link";
    $("link_title").title = "the link between the arm processes as each receiving end measured it, and the messages each end refused (forged, of another session, or replayed)";
    return;
  }
  $("link_delay").value = settings.delay_ms;
  $("link_jitter").value = settings.jitter_ms;
  $("link_loss").value = settings.loss;
  $("link_passivity").value = settings.passivity;
}

function showFaults(state) {
  const faults = [...new Set([...state.faults.master, ...state.faults.slave])];
  const errors = [...new Set([...state.errors.master, ...state.errors.slave])];
  live.latched = faults;
  const problems = ["master", "slave"]
    .map((arm) => [arm, [...state.faults[arm], ...state.errors[arm]]])
    .filter(([, list]) => list.length)
    .map(([arm, list]) => `${arm}: ${list.join(", ")}`);
  const aligning = state.phase && state.phase.slave === "align";
  badge("faults", problems.length ? "STOPPED — " + problems.join("; ")
    : aligning ? "arms aligning: the slave walks slowly to the master, hands off" : "arms OK",
  problems.length ? "bad" : aligning ? "warn" : "ok");
  $("estop").classList.toggle("latched", faults.includes("estop"));
  const stopped = faults.length > 0 || errors.length > 0;
  $("stopped_banner").hidden = !stopped;
  document.body.classList.toggle("latched", stopped);
  document.querySelectorAll(".latchable").forEach((b) => { b.disabled = stopped; b.title = stopped ? "the arms are stopped: reset first" : ""; });
  if (stopped) {
    $("stopped_cause").textContent = problems.join("; ");
    const lines = faults.map((f) => `${f}: ${FAULT_WORDS[f] || f}.`);
    if (faults.includes("overrun")) {
      lines.push(`Lateness now ${state.loop.lateness_us.toFixed(0)} µs, late ticks (over 500 µs) ${state.loop.late_ticks}, `
        + `missed deadlines ${state.loop.missed_ticks}. On a loaded machine this is the computer, not the arms.`);
    }
    if (errors.length) lines.push(`arm errors: ${errors.join(", ")}.`);
    lines.push("The arms stay in the damped stop until you press reset: it slows them to rest and gives way to a push, but holds no pose; an arm whose gravity model is off can sink slowly, so keep clear of it.");
    $("stopped_detail").textContent = lines.join(" ");
  }
  if (live.estopPending && faults.includes("estop")) {
    dismissAll("pending");
    say(`E-STOP took effect at ${new Date().toLocaleTimeString()}: both arms are latched in the damped stop`, "info");
    clearTimeout(live.estopPending);
    live.estopPending = null;
  }
}

function showTrial(state) {
  const running = state.trial_state === "running";
  const ended = ["completed", "aborted"].includes(state.trial_state);
  if (running && live.trialStart?.id !== state.trial_id) live.trialStart = { id: state.trial_id, t: state.t };
  if (state.trial_state === "armed") live.trialStart = null;
  $("trial_state").textContent = state.trial_state;
  $("trial_state").className = "state-" + state.trial_state;
  const trial = state.trial && state.trial.id === state.trial_id ? state.trial : null;
  $("trial_no").textContent = state.trial_id ? String(state.trial_id) : "–";
  const started = live.trialStart && live.trialStart.id === state.trial_id;
  // The server's trial clock (from the peg leaving the start hole), also for a page opened mid-trial.
  if (running) $("trial_clock").textContent = (state.trial_clock_s ?? (started ? state.t - live.trialStart.t : 0)).toFixed(1);
  else if (state.trial_state === "armed") $("trial_clock").textContent = "0.0";
  else if (ended && live.finalClock?.id === state.trial_id) $("trial_clock").textContent = live.finalClock.s.toFixed(2);
  else if (ended && state.trial_clock_s) $("trial_clock").textContent = state.trial_clock_s.toFixed(2);  // the server's, at its end
  $("trial_limit").textContent = trial && trial.max_time_s ? trial.max_time_s.toFixed(0) : "–";
  const phase = state.trial_state === "armed" ? "waiting for the peg to leave the start hole"
    : running ? (state.segment || "running") : state.trial_state === "idle" ? "–" : "ended";
  $("trial_phase").textContent = phase;
  $("trial_study").textContent = trial && trial.study
    ? `${trial.study.participant} · ${trial.study.condition} · repetition ${trial.study.repetition}` : "not a study trial";
  if (ended && live.trialSeen !== state.trial_id && state.trial_id) {
    live.trialSeen = state.trial_id;
    $("trial_measures").textContent = `trial ${state.trial_id} ${state.trial_state}: the recorder finalises it…`;
    showMeasures(state.trial_id);
  }
  if (["armed", "running"].includes(state.trial_state)) $("trial_measures").textContent = "";
  // A study trial's condition, weights and obstacles are its design: locked while it runs.
  const locked = !!(trial && trial.study && ["armed", "running"].includes(state.trial_state));
  document.body.classList.toggle("study-running", locked);
  document.querySelectorAll("#condition button, #w_real, #w_virtual, #gain, #distance, #fixture_apply, #link_panel input, #link_panel select, #link_apply, #obstacles input, #obstacles button, #ob_add")
    .forEach((el) => { el.disabled = locked; });
}

// -- a trial's result: the paper's measures and where its recording is -----------------
// The nested measures (all / fine / gross) with their unit symbols, from the recorder's
// finished trial; the trial clock then shows the server's final time.
const RESULT_ROWS = [
  ["time_s", "completion time", "s"], ["torque_error_nm", "torque error", "N·m"],
  ["energy_j", "energy", "J"], ["energy_positive_j", "energy, positive power", "J"],
];
const UNIT_SUFFIX = [["_nm", "N·m"], ["_ns", "N·s"], ["_n", "N"], ["_j", "J"], ["_s", "s"]];
const RESULT_TRIES = 40;  // ×0.5 s: the recorder finalises the trial first

// "max_contact_force_n" -> ["max contact force", "N"]
function measureLabel(key) {
  const hit = UNIT_SUFFIX.find(([suffix]) => key.endsWith(suffix));
  return hit ? [key.slice(0, -hit[0].length).replace(/_/g, " "), hit[1]] : [key.replace(/_/g, " "), ""];
}
const fmt = (v) => (v == null ? "–" : Math.abs(v) >= 100 ? v.toFixed(0) : Math.abs(v) >= 10 ? v.toFixed(2) : v.toFixed(3));

async function showMeasures(id, tries = RESULT_TRIES) {
  const out = await api("GET", `/trials/${id}`, undefined, { quiet: true }).catch(() => null);
  if (live.trialSeen !== id) return;  // a newer trial has begun
  if (!out || !out.measures) {
    if (tries > 0) setTimeout(() => showMeasures(id, tries - 1), 500);
    else if (out) $("trial_measures").textContent = `trial ${id} ${out.state || ""}: no measures recorded`;
    return;
  }
  const m = out.measures;
  if (m.time_s && m.time_s.all != null) {
    live.finalClock = { id, s: m.time_s.all };
    $("trial_clock").textContent = m.time_s.all.toFixed(2);
  }
  const box = $("trial_measures");
  box.textContent = "";
  const head = document.createElement("div");
  head.className = "results-head";
  head.textContent = `trial ${id} ${out.state || ""}${out.reason && out.reason !== out.state ? " (" + out.reason + ")" : ""}`;
  box.appendChild(head);
  const table = document.createElement("table");
  table.className = "results";
  table.id = "results_table";
  table.innerHTML = "<thead><tr><th>measure</th><th>all</th><th>fine</th><th>gross</th></tr></thead><tbody></tbody>";
  for (const [key, label, unit] of RESULT_ROWS) {
    const v = m[key];
    if (!v || typeof v !== "object") continue;
    const tr = document.createElement("tr");
    tr.dataset.measure = key;
    tr.innerHTML = "<th></th><td></td><td></td><td></td>";
    tr.cells[0].textContent = `${label} [${unit}]`;
    ["all", "fine", "gross"].forEach((part, k) => { tr.cells[k + 1].textContent = fmt(v[part]); });
    table.tBodies[0].appendChild(tr);
  }
  box.appendChild(table);
  const more = Object.entries(m).filter(([, v]) => typeof v === "number")
    .map(([k, v]) => { const [label, unit] = measureLabel(k); return `${label} ${fmt(v)}${unit ? " " + unit : ""}`; });
  if (more.length) {
    const p = document.createElement("p");
    p.className = "results-more";
    p.textContent = more.join(" · ");
    box.appendChild(p);
  }
  if (out.folder) box.appendChild(resultFiles(id, out));
}

// Links to the trial's folder, its Parquet log and its Rerun recording, and the folder's
// path with a copy button.
function resultFiles(id, out) {
  const p = document.createElement("p");
  p.className = "results-files";
  const link = (text, href, label) => {
    const a = document.createElement("a");
    a.href = href; a.textContent = text; a.target = "_blank"; a.rel = "noopener";
    a.setAttribute("aria-label", label);
    p.appendChild(a);
  };
  const base = `/api/trials/${id}/folder`;
  link("folder", base, `trial ${id}'s folder`);
  const name = (path) => path.split(/[\\/]/).pop();
  if (out.files?.parquet) link(name(out.files.parquet), `${base}/${encodeURIComponent(name(out.files.parquet))}`, `trial ${id}'s Parquet log`);
  if (out.files?.rrd) link(name(out.files.rrd), `${base}/${encodeURIComponent(name(out.files.rrd))}`, `trial ${id}'s Rerun recording (.rrd)`);
  const path = document.createElement("code");
  path.textContent = out.folder;
  path.title = out.folder;
  p.appendChild(path);
  const copy = document.createElement("button");
  copy.className = "small";
  copy.textContent = "copy path";
  copy.setAttribute("aria-label", `Copy trial ${id}'s folder path`);
  copy.onclick = () => navigator.clipboard.writeText(out.folder)
    .then(() => say(`Copied ${out.folder}`, "info"), () => say(`Copy refused by the browser: ${out.folder}`));
  p.appendChild(copy);
  return p;
}

// -- refusals, next to the control they concern ----------------------------------------
// `api` says a refusal in the message strip; `act` also marks the refused fields and
// writes the reason under them: the fields a validation error names, else those the
// server's reason names ("name"), else the ones `about` lists (an obstacle's spot: x, y).
// A success of the same action clears both.
function act(method, path, body, { fields = {}, slot = null, about = [] } = {}) {
  return api(method, path, body).then((out) => { clearRefusal(fields, slot); return out; }, (err) => {
    clearRefusal(fields, slot);
    if (err.unreachable) throw err;
    const detail = err.data && err.data.detail;
    let named = Array.isArray(detail)
      ? detail.map((e) => fields[e.loc[e.loc.length - 1]]).filter(Boolean)
      : Object.keys(fields).filter((k) => typeof detail === "string" && new RegExp(`\\b${k}\\b`).test(detail)).map((k) => fields[k]);
    if (!named.length && typeof detail === "string" && err.status !== 409) named = about;
    for (const id of named) {
      $(id).classList.add("refused");
      $(id).setAttribute("aria-invalid", "true");
    }
    if (slot) {
      $(slot).textContent = err.message;
      $(slot).hidden = false;
    }
    throw err;
  });
}

function clearRefusal(fields, slot) {
  for (const id of Object.values(fields)) {
    $(id).classList.remove("refused");
    $(id).removeAttribute("aria-invalid");
  }
  if (slot) { $(slot).hidden = true; $(slot).textContent = ""; }
}

// -- obstacles: the table follows the stream; an edited row waits for apply -------------
const round = (v) => (Math.round(v * 1000) / 1000).toString();

function showObstacles(list) {
  const body = $("obstacles").querySelector("tbody");
  const names = list.map((o) => o.name).join(",");
  if (body.dataset.names !== names) {
    body.dataset.names = names;
    body.innerHTML = "";
    for (const o of list) body.appendChild(obstacleRow(o.name));
  }
  for (const o of list) {
    const tr = body.querySelector(`tr[data-name="${o.name}"]`);
    if (!tr || tr.classList.contains("edited")) continue;
    const [ix, iy, ir] = tr.querySelectorAll("input");
    ix.value = round(o.x); iy.value = round(o.y); ir.value = round(o.radius);
  }
}

function obstacleRow(name) {
  const tr = document.createElement("tr");
  tr.dataset.name = name;
  tr.innerHTML = "<td class=name></td><td><input type=number step=0.01></td><td><input type=number step=0.01></td>"
    + "<td><input type=number step=0.005 min=0.005 max=0.1></td><td><button>apply</button> <button>delete</button></td>";
  tr.querySelector(".name").textContent = name;
  tr.querySelector(".name").title = name;
  const [mv, del] = tr.querySelectorAll("button");
  const [ix, iy, ir] = tr.querySelectorAll("input");
  [[ix, "x [m]"], [iy, "y [m]"], [ir, "radius r [m]"]].forEach(([i, what]) => i.setAttribute("aria-label", `${name}: ${what}`));
  mv.setAttribute("aria-label", `Apply ${name}'s position and radius`);
  del.setAttribute("aria-label", `Delete ${name}`);
  tr.querySelectorAll("input").forEach((i) => { i.oninput = () => tr.classList.add("edited"); });
  const settle = () => { tr.classList.remove("edited"); refreshObstacles(); };
  mv.onclick = () => api("PUT", "/obstacles/" + name, { x: +ix.value, y: +iy.value, radius: +ir.value })
    .then(settle, settle);  // a refusal puts the inputs back to where the obstacle is
  del.onclick = () => api("DELETE", "/obstacles/" + name).then(settle, () => {});
  return tr;
}

async function refreshObstacles() {
  const list = await api("GET", "/obstacles", undefined, { quiet: true }).catch(() => null);
  if (list) showObstacles(list);  // rows are rebuilt only when the names change: an edit survives
}

const LOST = "Connection to the console server lost: the badges are stale until it is back";
const BACK = "Connection to the console server is back";

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/api/stream");
  ws.onopen = () => {
    live.ws = ws;
    tellVisibility();
    const wasLost = live.connected === false && live.everConnected;
    live.connected = true;
    live.everConnected = true;
    badge("connection", "connected", "ok");
    if (wasLost) {
      viewAfterReconnect(); refreshObstacles();
      messages.get(LOST)?.querySelector(".dismiss").click();  // the loss is over: one line says so
      say(BACK, "info");
    }
  };
  ws.onmessage = (ev) => show(JSON.parse(ev.data));
  ws.onclose = (ev) => {
    const full = ev.code === 1013;  // the stream serves its cap of clients (the reason says so)
    if (live.connected && !full) {
      messages.get(BACK)?.querySelector(".dismiss").click();
      say(LOST);
    }
    live.connected = false;
    badge("connection", full ? ev.reason : "connection lost", "bad");
    document.body.classList.add("stale");
    setTimeout(connect, 1000);
  };
}

// The stream's rate and staleness, once a second.
setInterval(() => {
  const now = performance.now(), s = live.stats;
  const hz = (s.messages - (s.lastMessages || 0)) / ((now - (s.lastAt || s.since)) / 1000);
  s.lastMessages = s.messages; s.lastAt = now;
  badge("rate", `${hz.toFixed(0)} Hz`, hz > 5 ? "" : "bad");
  if (live.connected && now - live.lastAt > STALE_MS) {
    document.body.classList.add("stale");
    badge("connection", `stream stale ${((now - live.lastAt) / 1000).toFixed(0)} s`, "bad");
  } else if (live.connected) badge("connection", "connected", "ok");
}, 1000);

// -- health: the control process, the latched stop, storage ------------------------------
async function pollHealth() {
  try {
    const h = await api("GET", "/health", undefined, { quiet: true });
    if (!live.healthOk && performance.now() - live.lastAt < STALE_MS) document.body.classList.remove("stale");
    live.healthOk = true;
    $("unreachable_banner").hidden = true;
    const control = h.control || {};
    live.overrun = control.overrun;
    const alive = control.alive !== false;
    $("control_banner").hidden = alive;
    if (!alive) {
      const reason = control.reason || (control.exitcode != null ? `it exited with code ${control.exitcode}` : control.state || "");
      $("control_reason").textContent = reason ? `— ${reason}` : "";
    }
    if (control.realtime_enforced === false && !$("nort_banner")) {  // --allow-no-rt, in red
      const nort = document.createElement("div");
      nort.id = "nort_banner";
      nort.className = "banner stopped";
      nort.innerHTML = "<b>REAL TIME NOT ENFORCED</b> (--allow-no-rt): franky-sim or a rehearsal only, never with a person at the master.";
      $("banners").prepend(nort);
    }
    const storage = h.storage;
    $("storage_banner").hidden = !storage || storage.ok !== false;
    if (storage && storage.ok === false) $("storage_error").textContent = storage.error || "the recorder cannot write";
  } catch (err) {
    if (err.unreachable) {
      live.healthOk = false;
      $("unreachable_banner").hidden = false;
      document.body.classList.add("stale");
    }
  }
}
setInterval(pollHealth, HEALTH_MS);

// -- the participant screen: its address (with its key) and how its camera does ------------
async function pollParticipant() {
  try {
    const p = await api("GET", "/participant", undefined, { quiet: true });
    $("participant_link").href = p.url;
    let text = "not watched";
    if (p.error) text = `no camera: ${p.error}`;
    else if (p.source === "lab camera") text = "the lab's camera (its own frame rate and latency)";
    else if (p.watched && p.latency_ms != null) text = `${p.fps.toFixed(0)} fps · latency ${p.latency_ms.toFixed(0)} ms (link delay ${p.delay_ms.toFixed(0)} ms)`;
    $("participant_status").textContent = text;
  } catch (err) { /* the health poll shows an unreachable console */ }
}
pollParticipant();
setInterval(pollParticipant, 2000);

// -- the 3D view ---------------------------------------------------------------------------
// viser's client, framed from the partner loopback name (127.0.0.1 <-> localhost): another
// site, so Chromium runs it in its own process and the software-rendered scene cannot
// stall this page. On any other host it is framed from this origin. The view key (from
// GET /api/view) goes in the fragment; web/view-bridge.js adds it to viser's websocket.
const PARTNER = { "127.0.0.1": "localhost", localhost: "127.0.0.1" };
const VIEW_REOPEN_MS = 3000;  // after the server is back: time for viser to reconnect itself
const view = { info: null, origin: location.origin, open: false, opens: 0 };
// localStorage "haptwin.view-site" = "same" frames it from this origin instead (to compare,
// or where the partner name does not reach this server).
function viewOrigin() {
  const other = localStorage.getItem("haptwin.view-site") === "same" ? null : PARTNER[location.hostname];
  return other ? `${location.protocol}//${other}${location.port ? ":" + location.port : ""}` : location.origin;
}
function reloadView() {
  const on = $("view_on").checked && !!view.info;
  $("view").hidden = !on;
  view.origin = viewOrigin();
  view.open = false;
  const given = view.info && new URLSearchParams({ key: view.info.key, parent: location.origin });
  $("view").src = on ? `${view.origin}/view/#${given}` : "about:blank";
  $("view_note").textContent = view.info ? (on ? "" : "3D view switched off") : "3D view not available";
}
window.addEventListener("message", (event) => {
  if (event.origin !== view.origin || event.source !== $("view").contentWindow) return;
  if (event.data && event.data.haptwin === "view") { view.open = !!event.data.open; view.opens = event.data.opens; }
});
// After the server comes back: viser's client (1.1.1) tries to reconnect only once, so
// unless it is connected again within VIEW_REOPEN_MS the frame, never the page, is loaded
// again (the view key is the same for the same token).
function viewAfterReconnect() {
  setTimeout(() => { if ($("view_on").checked && view.info && !view.open) reloadView(); }, VIEW_REOPEN_MS);
}
// viser's own panel (connection, scene tree, Save Canvas) is a minimised bar in the
// view's corner unless asked for: the server places it through viser's API, for every page.
$("viser_panel").onchange = () => api("PUT", "/view/panel", { show: $("viser_panel").checked })
  .then((r) => { $("viser_panel").checked = r.panel; }, () => { $("viser_panel").checked = !$("viser_panel").checked; });
$("view_on").checked = localStorage.getItem("haptwin.view") !== "off";
$("view_on").onchange = () => { localStorage.setItem("haptwin.view", $("view_on").checked ? "on" : "off"); reloadView(); };

// -- controls ------------------------------------------------------------------------------
document.querySelectorAll("#condition button").forEach((b) => { b.onclick = () => api("PUT", "/condition", { condition: b.dataset.c }).catch(() => {}); });
for (const k of ["real", "virtual"]) {
  $("w_" + k).onchange = () => api("PUT", "/weights", { real: +$("w_real").value, virtual: +$("w_virtual").value }).catch(() => {});
}
document.querySelectorAll("#driver button").forEach((b) => { b.onclick = () => api("PUT", "/autopilot", { on: b.dataset.a === "true" }).catch(() => {}); });
$("fixture_apply").onclick = () => act("PUT", "/fixture", { gain: +$("gain").value, distance: +$("distance").value },
  { fields: { gain: "gain", distance: "distance" }, slot: "fixture_refusal" }).catch(() => {});
$("link_apply").onclick = () => {
  const body = { delay_ms: +$("link_delay").value, jitter_ms: +$("link_jitter").value, loss: +$("link_loss").value, passivity: $("link_passivity").value };
  act("PUT", "/link", body, { fields: { delay_ms: "link_delay", jitter_ms: "link_jitter", loss: "link_loss", passivity: "link_passivity" }, slot: "link_refusal" }).then((r) => {
    showLinkSettings(r.data.link);
    say(`Link: ${body.delay_ms} ms delay, ${body.jitter_ms} ms jitter, ${100 * body.loss} % loss, passivity ${body.passivity}; the arms align again`, "info");
  }, () => {});
};
$("start").onclick = () => act("POST", "/trials", { participant_seed: +$("participant").value, autopilot: true },
  { fields: { participant_seed: "participant" }, slot: "start_refusal" })
  .then((t) => say(`Trial ${t.id} armed: it starts when the peg leaves the start hole`, "info"), () => {});
$("stop").onclick = () => api("POST", "/trials/current/stop").catch(() => {});
const reset = () => api("POST", "/reset").then(() => dismissAll("info"), () => {});
$("reset").onclick = reset;
// Real arms: start the start-up motion an arm waits for (see /health, arms.<role>.awaiting).
$("confirm_motion").onclick = async () => {
  const h = await api("GET", "/health", undefined, { quiet: true }).catch(() => null);
  const arms = Object.values((h && h.control && h.control.arms) || {});
  const phase = arms.map((a) => a.awaiting).find((m) => m && m !== "none");
  if (!phase) return say("no arm waits for a start-up motion's confirmation");
  if (!window.confirm(`Start the ${phase} motion? Hands off the master; stand by the stop.`)) return;
  api("POST", `/confirm/${phase}`).catch(() => {});
};
// Task registration: the slave's measured peg tip as a part's place (/layout/register).
document.querySelectorAll("#register button").forEach((b) => {
  b.onclick = () => api("POST", "/layout/register", { point: b.dataset.p })
    .then((r) => say(`${b.textContent} registered at the peg tip (${r.tip.map((v) => v.toFixed(3)).join(", ")}) m: ${r.takes_effect}`, "info"), () => {});
});
$("banner_reset").onclick = reset;
$("estop").onclick = () => {
  say("E-STOP sent: waiting for the arms to confirm…", "info pending");
  api("POST", "/estop").then(() => {
    clearTimeout(live.estopPending);
    live.estopPending = setTimeout(() => {
      live.estopPending = null;
      dismissAll("pending");
      say("E-STOP sent but no latched stop seen in the stream within 3 s: use the hardware stop");
    }, 3000);
  }, (err) => {
    dismissAll("pending");
    say(`E-STOP NOT CONFIRMED (${err.message}): use the hardware stop`);
  });
};
$("control_restart").onclick = () => api("POST", "/control/restart")
  .then(() => say("A new control process started: the arms are stopped, reset before you go on", "info"), () => {});
$("ob_add").onclick = () => act("POST", "/obstacles", { name: $("ob_name").value, x: +$("ob_x").value, y: +$("ob_y").value },
  { fields: { name: "ob_name", x: "ob_x", y: "ob_y" }, slot: "ob_refusal", about: ["ob_x", "ob_y"] }).then(refreshObstacles, () => {});
$("messages_clear").onclick = () => dismissAll();
$("plots_pause").onclick = () => plots.pause(!plots.paused);
$("plots_csv").onclick = () => plots.csvSnapshot();
// The stream is told when this tab is hidden or shown: while no page is on screen the
// 3D view is not posed, and a hidden page gets one message a second.
function tellVisibility() {
  if (live.ws && live.ws.readyState === WebSocket.OPEN) live.ws.send(JSON.stringify({ visible: !document.hidden }));
}
document.addEventListener("visibilitychange", () => { tellVisibility(); plots.draw(true); });

plots.init($("plots"));
api("GET", "/view", undefined, { quiet: true }).then((info) => {
  view.info = info;
  $("viser_panel").checked = !!info.panel;
  reloadView();
}, () => reloadView());
refreshObstacles();
api("GET", "/link", undefined, { quiet: true }).then((r) => showLinkSettings(r.settings), () => {});
pollHealth();
connect();
