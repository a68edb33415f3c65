// haptwin pages: shared helpers. `api` calls the REST API with the page's cookie; a
// refusal or an unreachable server becomes a message in plain words in the page's
// #messages box, where it stays until dismissed.
"use strict";
const $ = (id) => document.getElementById(id);

// What each call does, in the words of the page's buttons.
const ACTIONS = [
  [/^POST \/estop$/, "E-STOP"], [/^POST \/reset$/, "Reset"], [/^POST \/trials$/, "Start trial"],
  [/^POST \/trials\/current\/stop$/, "Stop trial"], [/^PUT \/condition$/, "Condition"],
  [/^PUT \/weights$/, "Channel weights"], [/^PUT \/fixture$/, "Virtual fixtures"],
  [/^PUT \/autopilot$/, "Autopilot"], [/^PUT \/hand$/, "Hand"], [/^PUT \/link$/, "Network link"],
  [/^POST \/obstacles$/, "Add obstacle"], [/^PUT \/obstacles\//, "Move obstacle"],
  [/^DELETE \/obstacles\//, "Delete obstacle"], [/^POST \/control\/restart$/, "Restart control"],
  [/^POST \/participants\/\d+\/next-trial$/, "Next trial"], [/\/tlx$/, "TLX form"],
  [/^POST \/studies$/, "New study"], [/^POST \/studies\/\d+\/participants$/, "Add participant"],
  [/\/abort$/, "Abort trial"], [/\/report$/, "Report"], [/^POST \/layout\/register$/, "Register"],
];
const FIELDS = { x: "x", y: "y", radius: "radius r", height: "height", name: "name",
  gain: "gain k", distance: "distance d", real: "real weight", virtual: "virtual weight",
  code: "participant code", age: "age", trials_per_condition: "trials per condition",
  delay_ms: "delay", jitter_ms: "jitter", loss: "loss", passivity: "passivity" };

function actionName(method, path) {
  const key = `${method} ${path}`;
  const hit = ACTIONS.find(([re]) => re.test(key));
  return hit ? hit[1] : key;
}

// One pydantic validation error in plain words: "radius r must be at most 0.1".
function plainField(e) {
  const name = FIELDS[e.loc[e.loc.length - 1]] || e.loc.filter((p) => p !== "body").join(".") || "the request";
  const num = (e.msg.match(/-?\d+(\.\d+)?/) || [""])[0];
  const say = {
    less_than_equal: `must be at most ${num}`, less_than: `must be less than ${num}`,
    greater_than_equal: `must be at least ${num}`, greater_than: `must be more than ${num}`,
    missing: "is missing", float_parsing: "must be a number", int_parsing: "must be a whole number",
    finite_number: "must be a finite number", string_pattern_mismatch: "may hold only letters, digits and _",
    string_too_short: "must not be empty", string_too_long: `is too long (at most ${num} characters)`,
    multiple_of: `must be a multiple of ${num}`, extra_forbidden: "is not a setting here",
    bool_parsing: "must be on or off", json_invalid: "is not valid JSON",
    float_type: "must be a number", int_type: "must be a whole number", bool_type: "must be on or off",
  }[e.type];
  return `${name} ${say || e.msg.toLowerCase()}`;
}

// The server's reason for a refusal, in plain words.
function plainReason(status, data) {
  const detail = data && data.detail;
  if (status === 401) return "the access token is missing or wrong: open the address haptwin up printed";
  if (status === 409 && data.latched) {
    return `the arms are stopped (${data.latched.join(", ")} latched): press reset first`;
  }
  if (data && Array.isArray(data.errors)) return data.errors.map(plainField).join("; ");
  if (Array.isArray(detail)) return detail.map(plainField).join("; ");
  let text = typeof detail === "string" ? detail : `the server answered ${status}`;
  const band = text.match(/([\d.]+) m from the base axis is outside the reachable band \[([\d.]+), ([\d.]+)\] m/);
  if (band) {
    text = `that spot is outside the table: it is ${(+band[1]).toFixed(2)} m from the slave's base, `
      + `objects must stand ${band[2]}–${band[3]} m from it`;
  }
  if (status === 503) return `the control process is not running (${text})`;
  return text;
}

// -- messages: a fixed box; each message stays until its × is pressed ---------------------
const messages = new Map();  // text -> element

function say(text, kind = "error") {
  const box = $("messages");
  if (!box) return;
  const old = messages.get(text);
  if (old) {
    const n = +(old.dataset.count || 1) + 1;
    old.dataset.count = n;
    old.querySelector(".count").textContent = `×${n}`;
    old.querySelector(".when").textContent = new Date().toLocaleTimeString();
    box.prepend(old);
    return old;
  }
  const el = document.createElement("div");
  el.className = "msg " + kind;
  el.innerHTML = '<span class="when"></span> <span class="text"></span> <span class="count"></span><button class="dismiss" title="dismiss">×</button>';
  el.querySelector(".when").textContent = new Date().toLocaleTimeString();
  el.querySelector(".text").textContent = text;
  el.querySelector(".dismiss").onclick = () => { messages.delete(text); el.remove(); };
  messages.set(text, el);
  box.prepend(el);
  return el;
}

function dismissAll(kind) {
  for (const [text, el] of messages) {
    if (!kind || el.classList.contains(kind)) { messages.delete(text); el.remove(); }
  }
}

// Once an action succeeds, its earlier refusals ("TLX form not saved: …", "Next trial
// refused: …") are out of date: they go. `what` is the action's name in ACTIONS.
function dismissAction(what) {
  for (const [text, el] of messages) {
    if (el.classList.contains("error") && text.startsWith(`${what} `)) { messages.delete(text); el.remove(); }
  }
}

// Every /api call: the CSRF header, plain-word refusals, and a message when the server
// cannot be reached. Throws after saying so; `quiet` leaves the saying to the caller.
async function api(method, path, body, { quiet = false } = {}) {
  const what = actionName(method, path);
  let response;
  try {
    response = await fetch("/api" + path, {
      method, credentials: "same-origin",
      headers: { "X-Haptwin-Client": "console", ...(body ? { "Content-Type": "application/json" } : {}) },
      body: body ? JSON.stringify(body) : undefined,
    });
  } catch (err) {
    const text = `${what} not sent: the server cannot be reached`;
    if (!quiet) say(text);
    throw Object.assign(new Error(text), { unreachable: true });
  }
  const data = await response.json().catch(() => ({}));
  if (!response.ok) {
    const text = `${what} refused: ${plainReason(response.status, data)}`;
    if (!quiet) say(text);
    throw Object.assign(new Error(text), { status: response.status, data });
  }
  return data;
}
