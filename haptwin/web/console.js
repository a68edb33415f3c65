// haptwin console: controls call the REST API, the stream feeds the status and plots.
"use strict";
const history = [];  // [t, torque_error, master tau_cmd[7]]
const HISTORY_S = 10;
const COLORS = ["#2563eb", "#dc2626", "#16a34a", "#9333ea", "#ea580c", "#0891b2", "#4b5563"];

function plot(canvas, series, lo, hi) {
  const g = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
  g.clearRect(0, 0, w, h);
  if (history.length < 2) return;
  const t1 = history[history.length - 1][0], t0 = t1 - HISTORY_S;
  g.strokeStyle = "#e5e7eb"; g.beginPath(); g.moveTo(0, h * hi / (hi - lo)); g.lineTo(w, h * hi / (hi - lo)); g.stroke();
  series.forEach((pick, k) => {
    g.strokeStyle = COLORS[k % COLORS.length]; g.beginPath();
    history.forEach((p, i) => {
      const x = (p[0] - t0) / HISTORY_S * w, y = h * (hi - pick(p)) / (hi - lo);
      i ? g.lineTo(x, y) : g.moveTo(x, y);
    });
    g.stroke();
  });
}

function show(state) {
  $("control").textContent = state.control_alive ? "control: running" : "control: DOWN";
  $("control").className = "badge " + (state.control_alive ? "ok" : "bad");
  if (state.t === undefined) return;
  document.querySelectorAll("#condition button").forEach((b) => b.classList.toggle("active", b.dataset.c === state.condition));
  for (const k of ["real", "virtual"]) {
    if (document.activeElement !== $("w_" + k)) $("w_" + k).value = state.weights[k];
    $("w_" + k + "_v").textContent = state.weights[k].toFixed(2);
  }
  if (document.activeElement !== $("gain")) $("gain").value = state.fixture.gain;
  if (document.activeElement !== $("distance")) $("distance").value = state.fixture.distance;
  $("trial_state").textContent = state.trial_state;
  $("trial_info").textContent = state.trial
    ? `trial ${state.trial.id}, participant ${state.trial.participant_seed}` : "no trial yet";
  document.querySelectorAll("#driver button").forEach((b) => b.classList.toggle("active", (b.dataset.a === "true") === state.autopilot));
  $("t").textContent = state.t.toFixed(2);
  const faults = [...new Set([...state.faults.master, ...state.faults.slave])];
  const problems = ["master", "slave"]
    .map((arm) => [arm, [...state.faults[arm], ...state.errors[arm]]])
    .filter(([, list]) => list.length)
    .map(([arm, list]) => `${arm}: ${list.join(", ")}`);
  $("faults").textContent = problems.length ? "STOPPED — " + problems.join("; ") : "arms OK";
  $("faults").className = "badge " + (problems.length ? "bad" : "ok");
  $("estop").classList.toggle("latched", faults.includes("estop"));
  $("lateness").textContent = state.loop.lateness_us.toFixed(1);
  $("compute").textContent = state.loop.compute_us.toFixed(0);
  $("late").textContent = state.loop.late_ticks;
  $("missed").textContent = state.loop.missed_ticks;
  const norm = (v) => Math.sqrt(v.reduce((a, x) => a + x * x, 0));
  history.push([state.t, state.torque_error_nm, state.master.tau_cmd, state.slave.tau_ext,
    [norm(state.channels.real), norm(state.channels.virtual), norm(state.channels.mixed)],
    state.loop.lateness_us]);
  while (history.length && history[0][0] < state.t - HISTORY_S) history.shift();
  if (history.length > 1 && history[history.length - 2][0] > state.t) history.length = 0;  // reset
  plot($("plot_error"), [(p) => p[1]], 0, 2);
  const joints = [0, 1, 2, 3, 4, 5, 6];
  plot($("plot_master"), joints.map((j) => (p) => p[2][j]), -10, 10);
  plot($("plot_slave"), joints.map((j) => (p) => p[3][j]), -10, 10);
  plot($("plot_channels"), [0, 1, 2].map((k) => (p) => p[4][k]), 0, 10);
  plot($("plot_lateness"), [(p) => Math.min(p[5], 1000)], 0, 1000);
}

async function refreshObstacles() {
  const list = await api("GET", "/obstacles");
  const body = $("obstacles").querySelector("tbody");
  body.innerHTML = "";
  for (const o of list) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td>${o.name}</td><td><input type=number step=0.01 value=${o.x}></td><td><input type=number step=0.01 value=${o.y}></td><td><input type=number step=0.005 min=0.005 max=0.1 value=${o.radius}></td><td><button>apply</button> <button>delete</button></td>`;
    const [mv, del] = tr.querySelectorAll("button");
    const [ix, iy, ir] = tr.querySelectorAll("input");
    mv.onclick = () => api("PUT", "/obstacles/" + o.name, { x: +ix.value, y: +iy.value, radius: +ir.value }).then(refreshObstacles, () => {});
    del.onclick = () => api("DELETE", "/obstacles/" + o.name).then(refreshObstacles, () => {});
    body.appendChild(tr);
  }
}

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/api/stream");
  ws.onopen = () => { $("connection").textContent = "connected"; $("connection").className = "badge ok"; };
  ws.onmessage = (ev) => show(JSON.parse(ev.data));
  ws.onclose = () => {
    $("connection").textContent = "connection lost"; $("connection").className = "badge bad";
    setTimeout(connect, 1000);
  };
}

document.querySelectorAll(".legend").forEach((el) => {
  el.innerHTML = COLORS.map((c, j) => `<b style="color:${c}">${j + 1}</b>`).join(" ");
});
document.querySelectorAll("#condition button").forEach((b) => { b.onclick = () => api("PUT", "/condition", { condition: b.dataset.c }).catch(() => {}); });
for (const k of ["real", "virtual"]) {
  $("w_" + k).onchange = () => api("PUT", "/weights", { real: +$("w_real").value, virtual: +$("w_virtual").value }).catch(() => {});
}
document.querySelectorAll("#driver button").forEach((b) => { b.onclick = () => api("PUT", "/autopilot", { on: b.dataset.a === "true" }).catch(() => {}); });
$("fixture_apply").onclick = () => api("PUT", "/fixture", { gain: +$("gain").value, distance: +$("distance").value }).catch(() => {});
$("start").onclick = () => api("POST", "/trials", { participant_seed: +$("participant").value, autopilot: $("autopilot_start").checked }).catch(() => {});
$("stop").onclick = () => api("POST", "/trials/current/stop").catch(() => {});
$("reset").onclick = () => api("POST", "/reset").catch(() => {});
$("estop").onclick = () => api("POST", "/estop").catch(() => {});
$("ob_add").onclick = () => api("POST", "/obstacles", { name: $("ob_name").value, x: +$("ob_x").value, y: +$("ob_y").value }).then(refreshObstacles, () => {});
api("GET", "/view").then(
  () => { $("view").src = "/view/"; },  // viser's client, relayed through this server
  () => { $("view_note").textContent = "3D view not available"; });
refreshObstacles().catch(() => {});
connect();
