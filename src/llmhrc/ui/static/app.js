// llmhrc supervisor: plain JavaScript, no framework, nothing loaded from outside.
//
// Events come over the websocket /ws (first the bus history, then live); after each burst of
// events the page reads GET /api/status, the one source of truth for the state, the plan tree, the
// question, the help request and the teaching proposal. The head camera is an <img> reloaded from
// /api/camera.jpg a few times a second. Teleoperation messages go over the websocket.
"use strict";

const $ = (id) => document.getElementById(id);
const BUSY = ["planning", "running", "paused", "teaching"]; // the session's worker is at work
const MOVING = ["running", "paused", "teaching"]; // the robot may move: stop applies
const TEACHABLE = ["needs_help", "paused", "failed", "stopped", "teaching", "teach_review"];
const EDITABLE = ["review", "needs_help", "paused", "stopped"];
const CAMERA_PERIOD_MS = 250; // 4 frames a second at most
const TELEOP_PERIOD_MS = 66; // 15 messages a second while the hand moves (the server stops it after 0.5 s of silence)
const MAX_LINEAR = 0.25; // m/s, llmhrc.teleop.devices.MAX_LINEAR
const MAX_ANGULAR = 1.0; // rad/s

const ui = {
  token: null,
  ws: null,
  wsRetry: 500,
  status: null,
  statusTimer: null,
  eventCount: 0,
  editing: null, // [subtask, call] being replaced; [subtask, null]: a call being added
  gripperClosed: false,
  teaching: false, // a demonstration is being recorded (it may be paused)
  seenRun: new Set(), // runs whose first scan has been told in the chat
};

// ---------------------------------------------------------------------------------------- token

function readToken() {
  const url = new URL(window.location.href);
  const fromUrl = url.searchParams.get("token");
  if (fromUrl) {
    sessionStorage.setItem("llmhrc-token", fromUrl);
    url.searchParams.delete("token"); // keep it out of the address bar and the history
    window.history.replaceState(null, "", url.pathname + url.search + url.hash);
    return fromUrl;
  }
  return sessionStorage.getItem("llmhrc-token");
}

function askToken() {
  const dialog = $("token-dialog");
  if (!dialog.open) dialog.showModal();
}

$("token-form").addEventListener("submit", () => {
  const t = $("token-input").value.trim();
  if (!t) return;
  ui.token = t;
  sessionStorage.setItem("llmhrc-token", t);
  start();
});

// ---------------------------------------------------------------------------------------- API

class ApiError extends Error {}

async function api(path, body) {
  const opts = { method: body === undefined ? "GET" : "POST", headers: { Authorization: `Bearer ${ui.token}` } };
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body === null ? {} : body);
  }
  let res;
  try {
    res = await fetch(path, opts);
  } catch (e) {
    throw new ApiError(`the supervisor is not reachable (${e.message})`);
  }
  if (res.status === 401) {
    askToken();
    throw new ApiError("the token is missing or wrong");
  }
  const data = res.headers.get("content-type")?.includes("json") ? await res.json() : null;
  if (!res.ok) throw new ApiError(detailText(data) || `${res.status} ${res.statusText}`);
  return data;
}

function detailText(data) {
  if (!data || data.detail === undefined) return "";
  if (typeof data.detail === "string") return data.detail;
  if (Array.isArray(data.detail)) return data.detail.map((d) => `${(d.loc || []).slice(1).join(".")}: ${d.msg}`).join("; ");
  return JSON.stringify(data.detail);
}

async function act(path, body) {
  try {
    const out = await api(path, body === undefined ? null : body);
    scheduleStatus(0);
    return out;
  } catch (e) {
    toast(e.message, true);
    return undefined;
  }
}

function toast(text, error = false) {
  const el = document.createElement("div");
  el.className = error ? "toast error" : "toast";
  el.textContent = text;
  $("toasts").append(el);
  setTimeout(() => el.remove(), error ? 7000 : 3500);
}

// ---------------------------------------------------------------------------------------- events

function connect() {
  const proto = window.location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${window.location.host}/ws?token=${encodeURIComponent(ui.token)}`);
  ui.ws = ws;
  let fresh = true;
  ws.onopen = () => {
    ui.wsRetry = 500;
    setConn(true);
  };
  ws.onmessage = (msg) => {
    if (fresh) {
      clearLogs(); // the server sends its whole history on every connection
      fresh = false;
    }
    let ev;
    try {
      ev = JSON.parse(msg.data);
    } catch {
      return;
    }
    onEvent(ev);
  };
  ws.onclose = (e) => {
    setConn(false);
    if (ui.ws !== ws) return;
    ui.ws = null;
    if (e.code === 4401) {
      askToken();
      return;
    }
    setTimeout(connect, ui.wsRetry);
    ui.wsRetry = Math.min(ui.wsRetry * 2, 5000);
  };
}

function setConn(up) {
  const el = $("conn");
  el.className = up ? "conn conn-up" : "conn conn-down";
  el.textContent = up ? "live" : "offline";
}

function clearLogs() {
  ui.seenRun.clear();
  $("chat-log").replaceChildren();
  $("event-log").replaceChildren();
  ui.eventCount = 0;
}

function onEvent(ev) {
  if (ev.kind === "error") {
    toast(ev.detail, true);
    return;
  }
  if (ev.kind === "pong") return;
  logEvent(ev);
  chatFor(ev);
  if (ev.kind === "teach_started") ui.teaching = true;
  if (["taught", "teach_discarded", "run_started", "task_done", "task_failed"].includes(ev.kind)) ui.teaching = false;
  if (ev.kind === "taught") loadSkills();
  scheduleStatus(120);
}

function logEvent(ev) {
  const li = document.createElement("li");
  const k = document.createElement("span");
  k.className = "k";
  k.textContent = ev.kind;
  const rest = Object.fromEntries(Object.entries(ev).filter(([key]) => !["kind", "time", "run"].includes(key)));
  li.append(`${clock(ev.time)}  `, k, JSON.stringify(rest));
  const log = $("event-log");
  log.append(li);
  while (log.children.length > 500) log.firstChild.remove();
  log.scrollTop = log.scrollHeight;
  ui.eventCount += 1;
  $("event-count").textContent = `(${ui.eventCount})`;
}

function clock(t) {
  return t ? new Date(t * 1000).toLocaleTimeString() : "";
}

function chatFor(ev) {
  const say = (cls, text) => addChat(cls, text, ev.time);
  switch (ev.kind) {
    case "run_started":
      if (ev.command) say("user", ev.command);
      break;
    case "perceived": // the scan for planning; the executor's fresh scans go to the event log only
      if (ev.objects && !ui.seenRun.has(ev.run)) {
        ui.seenRun.add(ev.run);
        say("info", `I see ${ev.objects.map((o) => o.name || o).join(", ") || "nothing"}.`);
      }
      break;
    case "looked_again": {
      const views = (ev.views || []).map((v) => (v.failed ? `${v.how} (failed)` : `${v.how}: ${v.found.length ? "found " + v.found.join(", ") : "nothing new"}`));
      say("info", `I looked again (${(ev.reasons || []).join("; ")}): ${views.join("; ") || ev.why_none || "no view"}.`);
      break;
    }
    case "question":
      say("question", `${ev.question} (${(ev.choices || []).join(", ")})`);
      break;
    case "understood":
      say("plan", `I understood: ${ev.words}`);
      break;
    case "refused":
      say("fail", ev.text || `I won't do that: ${ev.reason || ""}`);
      break;
    case "plan_ready":
      say("plan", ev.feasible === false ? `Plan ready, but it may not reach the goal: ${ev.reason || ""}` : "Plan ready for review.");
      break;
    case "plan_edited":
      say("plan", `Plan edited: ${describeEdit(ev.edit)}`);
      break;
    case "step_failed":
      say("fail", `${ev.text} failed: ${ev.failure || ""}${ev.detail ? ` (${ev.detail})` : ""}`);
      break;
    case "help_needed":
      say("fail", `I need help with this step: ${ev.reason || ""}. Teach me, edit the plan, or stop.`);
      break;
    case "paused":
    case "resumed":
      say("info", ev.kind === "paused" ? "Paused: the robot holds where it is." : "Resumed.");
      break;
    case "stopped":
      say("info", `Stopped${ev.latency_ms != null ? ` (robot held after ${Number(ev.latency_ms).toFixed(0)} ms)` : ""}.`);
      break;
    case "estopped":
      say("fail", `EMERGENCY STOP${ev.latency_ms != null ? ` (${Number(ev.latency_ms).toFixed(0)} ms)` : ""}. Reset to move again.`);
      break;
    case "teach_started":
      say("teach", `Teaching${ev.demonstrator ? ` (${ev.demonstrator})` : ""}: drive the robot through the step.`);
      break;
    case "taught":
      say("teach", `Learned ${(ev.skills || []).join(", ")} and saved them in the skill library.`);
      break;
    case "teach_discarded":
      say("info", `Demonstration discarded${ev.reason ? `: ${ev.reason}` : ""}.`);
      break;
    case "task_done":
      say(ev.success === false ? "fail" : "ok", ev.success === false ? `Finished, but the goal does not hold: ${ev.reason || ""}` : `Success: ${ev.reason || "task done"}.`);
      break;
    case "task_failed":
      say("fail", `Task failed: ${ev.reason || ev.failure || ""}`);
      break;
    case "message": // while teaching, the session's running commentary goes to the teach panel
      if (ui.teaching) $("teach-status").textContent = ev.text || "";
      else say("info", ev.text || "");
      break;
    default:
      break;
  }
}

function describeEdit(edit) {
  if (!edit) return "";
  if (typeof edit === "string") return edit;
  const where = `step ${Number(edit.subtask) + 1}${edit.call != null ? `.${Number(edit.call) + 1}` : ""}`;
  if (edit.kind === "replace") return `${where}: ${edit.old ? `${edit.old} → ` : ""}${edit.new}`;
  if (edit.kind === "insert") return `${edit.new} added to step ${Number(edit.subtask) + 1}`;
  return `${where} deleted${edit.old ? ` (${edit.old})` : ""}`;
}

function addChat(cls, text, time) {
  const li = document.createElement("li");
  li.className = `msg msg-${cls}`;
  li.textContent = text;
  const when = document.createElement("span");
  when.className = "when";
  when.textContent = clock(time);
  li.append(when);
  const log = $("chat-log");
  log.append(li);
  log.scrollTop = log.scrollHeight;
}

// ---------------------------------------------------------------------------------------- status

function scheduleStatus(delay) {
  clearTimeout(ui.statusTimer);
  ui.statusTimer = setTimeout(refreshStatus, delay);
}

async function refreshStatus() {
  clearTimeout(ui.statusTimer);
  try {
    render(await api("/api/status"));
  } catch (e) {
    setBanner(e.message);
  }
  ui.statusTimer = setTimeout(refreshStatus, 1000);
}

function setBanner(text, ok = false) {
  const b = $("banner");
  b.hidden = !text;
  b.textContent = text || "";
  b.className = ok ? "banner ok" : "banner";
}

function render(st) {
  ui.status = st;
  const state = st.state || "idle";
  const badge = $("state");
  badge.textContent = state.replace("_", " ");
  badge.className = `state state-${state}`;
  badge.dataset.state = state;
  const simTime = st.sim_time ?? st.time;
  if (st.library) $("skills-path").textContent = st.library;
  $("sim-time").textContent = typeof simTime === "number" ? `t = ${simTime.toFixed(1)} s` : "";
  $("btn-pause").disabled = state !== "running" && state !== "teaching";
  $("btn-resume").disabled = state !== "paused";
  $("btn-stop").disabled = !MOVING.includes(state);
  $("btn-reset").disabled = BUSY.includes(state);
  $("btn-estop").classList.toggle("latched", state === "estopped");
  setBanner(state === "estopped" ? "Emergency stop: actuation is cut. Press Reset when it is safe to move again." : "");
  renderChat(st);
  renderPlan(st);
  renderTeach(st);
}

function renderChat(st) {
  const q = st.state === "question" ? st.question : null;
  const box = $("choices");
  box.replaceChildren();
  box.hidden = !q;
  if (q) {
    for (const choice of q.choices || []) {
      const b = document.createElement("button");
      b.className = "btn";
      b.textContent = choice;
      b.addEventListener("click", () => act("/api/answer", { choice }));
      box.append(b);
    }
  }
  const input = $("chat-input");
  const busy = BUSY.includes(st.state) || st.state === "teach_review" || st.state === "estopped";
  input.disabled = busy;
  $("chat-send").disabled = busy;
  input.placeholder = q
    ? "Answer the question (or click a choice)"
    : st.state === "estopped"
      ? "Emergency stop: press Reset first"
      : st.state === "teach_review"
        ? "Save or discard the demonstration first"
        : busy
          ? `The robot is ${st.state.replace("_", " ")}…`
        : "Tell the robot what to do, e.g. warm up the apple";
}

$("chat-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const input = $("chat-input");
  const text = input.value.trim();
  if (!text) return;
  const isAnswer = ui.status?.state === "question";
  const out = await act(isAnswer ? "/api/answer" : "/api/command", isAnswer ? { choice: text } : { command: text });
  if (out !== undefined) input.value = "";
});

// ---------------------------------------------------------------------------------------- plan tree

function renderPlan(st, force = false) {
  const tree = $("plan-tree");
  const plan = st.plan;
  $("plan-command").textContent = st.command ? `“${st.command}”` : "";
  const understood = $("understood");
  understood.hidden = !st.understood && !st.refusal;
  if (st.understood) {
    $("understood-words").textContent = `I understood: ${st.understood.words}`;
    $("understood-goal").textContent = st.understood.goal.map((stage) => stage.join(" ∧ ")).join("  →  ");
  } else if (st.refusal) {
    $("understood-words").textContent = `Refused: ${st.refusal.reason}`;
    $("understood-goal").textContent = st.refusal.alternatives.length ? `I can: ${st.refusal.alternatives.join("; ")}` : "";
  }
  understood.classList.toggle("refused", Boolean(st.refusal));
  $("review-bar").hidden = st.state !== "review";
  // a plan the feasibility check rejects runs only when the person says so, having read why
  const blocked = st.state === "review" ? st.blocked : null;
  $("review-text").textContent = blocked
    ? `This plan cannot work as it is: ${blocked}. Edit it, give another command, or run it anyway.`
    : "Review the plan: edit steps if needed, then run it.";
  $("btn-approve").disabled = Boolean(blocked);
  $("btn-run-anyway").hidden = !blocked;
  renderHelp(st);
  const typing = document.activeElement?.classList.contains("replace-input");
  if (!force && ui.editing && typing) return; // do not wipe a call being typed
  tree.replaceChildren();
  tree.classList.toggle("editable", EDITABLE.includes(st.state));
  if (!plan || !plan.subtasks || !plan.subtasks.length) {
    const p = document.createElement("p");
    p.className = "empty";
    p.textContent = st.state === "planning" ? "Planning…" : "No plan yet. Give the robot a command.";
    tree.append(p);
    return;
  }
  plan.subtasks.forEach((sub, i) => tree.append(subtaskNode(sub, i)));
}

function subtaskNode(sub, i) {
  const box = document.createElement("div");
  box.className = `subtask status-${sub.status || "pending"}`;
  box.dataset.subtask = i;
  const head = document.createElement("div");
  head.className = "subtask-head";
  const idx = document.createElement("span");
  idx.className = "index";
  idx.textContent = `${i + 1}`;
  const title = document.createElement("span");
  title.className = "title";
  title.textContent = sub.description || `sub-task ${i + 1}`;
  const actions = editActions([
    ["add a call at the end", "+", () => { ui.editing = [i, null]; renderPlan(ui.status, true); focusEditor(); }],
  ]);
  head.append(idx, title, actions, statusBadge(sub.status));
  if (sub.infeasible) head.title = "the feasibility check doubts the basic library can do this sub-task";
  const calls = document.createElement("ol");
  calls.className = "calls";
  (sub.calls || []).forEach((call, j) => calls.append(callNode(call, i, j)));
  if (ui.editing && ui.editing[0] === i && ui.editing[1] === null) {
    const li = document.createElement("li");
    li.className = "call";
    li.append(callEditor("", i, null));
    calls.append(li);
  }
  box.append(head, calls);
  return box;
}

function callNode(call, i, j) {
  const li = document.createElement("li");
  const status = call.status || "pending";
  li.className = `call status-${status}`;
  li.dataset.subtask = i;
  li.dataset.call = j;
  if (ui.editing && ui.editing[0] === i && ui.editing[1] === j) {
    li.append(callEditor(call.text, i, j));
    return li;
  }
  const code = document.createElement("code");
  code.textContent = call.text;
  const actions = editActions([
    ["replace this call", "✎", () => { ui.editing = [i, j]; renderPlan(ui.status, true); focusEditor(); }],
    ["delete this call", "✕", () => act("/api/plan", { kind: "delete", subtask: i, call: j })],
  ]);
  li.append(code, actions, statusBadge(status));
  return li;
}

function editActions(items) {
  const span = document.createElement("span");
  span.className = "edit-actions";
  for (const [label, glyph, fn] of items) {
    const b = document.createElement("button");
    b.className = "btn btn-small";
    b.title = label;
    b.setAttribute("aria-label", label);
    b.textContent = glyph;
    b.addEventListener("click", fn);
    span.append(b);
  }
  return span;
}

function callEditor(text, i, j) {
  // j null: a new call appended to sub-task i (insert); else a replacement of call j
  const form = document.createElement("form");
  form.className = "call-edit";
  const input = document.createElement("input");
  input.value = text;
  input.className = "replace-input";
  input.setAttribute("aria-label", j === null ? "new motion call" : "replacement motion call");
  input.placeholder = "e.g. dmp_publish(open_oven_handle)";
  const ok = document.createElement("button");
  ok.className = "btn btn-small btn-primary";
  ok.type = "submit";
  ok.textContent = j === null ? "Add" : "Replace";
  const cancel = document.createElement("button");
  cancel.className = "btn btn-small";
  cancel.type = "button";
  cancel.textContent = "Cancel";
  const done = () => { ui.editing = null; renderPlan(ui.status, true); };
  cancel.addEventListener("click", done);
  input.addEventListener("keydown", (e) => { if (e.key === "Escape") done(); });
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const edit = { kind: j === null ? "insert" : "replace", subtask: i, call: j, new: input.value.trim() };
    const out = await act("/api/plan", edit);
    if (out !== undefined) done();
  });
  form.append(input, ok, cancel);
  return form;
}

function focusEditor() {
  const input = document.querySelector(".replace-input");
  if (input) { input.focus(); input.select(); }
}

function statusBadge(status) {
  const s = status || "pending";
  const b = document.createElement("span");
  b.className = `badge badge-${s}`;
  b.textContent = s;
  return b;
}

const HELP_ACTIONS = {
  // an option the session offers -> [button label, what it does]
  teach: ["Teach this step", () => startTeaching(ui.status?.help?.subtask ?? null)],
  retry: ["Retry", () => act("/api/approve")],
  skip: ["Skip", () => act("/api/skip")],
  "run anyway": ["Run anyway", () => act("/api/approve_anyway")],
};

function renderHelp(st) {
  const help = st.state === "needs_help" ? st.help : null;
  $("help-bar").hidden = !help;
  if (!help) return;
  const where = help.subtask != null ? `step ${Number(help.subtask) + 1}${help.call != null ? `.${Number(help.call) + 1}` : ""}` : "a step";
  $("help-text").textContent = `The robot needs help with ${where}: ${help.reason || "it failed"}. Teach it, edit the plan, or give a new command.`;
  const actions = document.querySelector("#help-bar .help-actions");
  const options = (help.options || ["teach"]).filter((o) => HELP_ACTIONS[o]);
  if (actions.dataset.options === options.join()) return;
  actions.dataset.options = options.join();
  actions.replaceChildren(...options.map((o, k) => {
    const b = document.createElement("button");
    b.className = k === 0 ? "btn btn-primary" : "btn";
    b.dataset.option = o;
    b.textContent = HELP_ACTIONS[o][0];
    b.addEventListener("click", HELP_ACTIONS[o][1]);
    return b;
  }));
}

// ---------------------------------------------------------------------------------------- teach panel

function renderTeach(st) {
  const state = st.state;
  const panel = $("teach");
  panel.hidden = !TEACHABLE.includes(state);
  if (state === "teaching") ui.teaching = true;
  else if (state !== "paused") ui.teaching = false;
  const teaching = ui.teaching;
  const review = state === "teach_review";
  $("teach-setup").hidden = teaching || review;
  $("teach-live").hidden = !teaching;
  $("teach-review").hidden = !review;
  $("teach-state").textContent = teaching ? (state === "paused" ? "recording paused" : "● recording") : review ? "review the demonstration" : "";
  teleop.active = teaching && state === "teaching";
  const select = $("teach-subtask");
  const subtasks = st.plan?.subtasks || [];
  const want = st.help?.subtask ?? st.teach?.subtask ?? select.value;
  const options = subtasks.map((s, i) => [String(i), `${i + 1}. ${s.description}`]);
  if (select.options.length !== options.length || [...select.options].some((o, k) => o.textContent !== options[k][1])) {
    select.replaceChildren(...options.map(([v, label]) => new Option(label, v)));
  }
  if (want != null && want !== "") select.value = String(want);
  if (review) renderProposal(st.teach || {});
}

function renderProposal(teach) {
  const box = $("teach-names");
  const names = teach.skills || [];
  const existing = [...box.querySelectorAll("input")].map((i) => i.dataset.suggested);
  if (existing.join() !== names.join()) {
    box.replaceChildren(...names.map((name) => {
      const input = document.createElement("input");
      input.value = name;
      input.dataset.suggested = name;
      input.setAttribute("aria-label", `name for ${name}`);
      return input;
    }));
  }
  const segs = teach.segment_seconds || [];
  const parts = [];
  if (teach.demo_seconds != null) parts.push(`demonstration ${Number(teach.demo_seconds).toFixed(1)} s`);
  if (segs.length) parts.push(`segments ${segs.map((s) => `${Number(s).toFixed(1)} s`).join(", ")}`);
  if (teach.sequence?.length) parts.push(`new sequence: ${teach.sequence.join(" → ")}`);
  $("teach-segments").textContent = parts.join(" · ");
}

$("btn-record").addEventListener("click", () => {
  const v = $("teach-subtask").value;
  startTeaching(v === "" ? null : Number(v));
});

async function startTeaching(subtask) {
  if (ui.status?.state === "paused") {
    // a paused run is stopped first (the robot holds); teaching then starts from where it stands
    if ((await act("/api/stop")) === undefined) return;
    for (let k = 0; k < 50 && ui.status?.state !== "stopped"; k += 1) {
      await new Promise((r) => setTimeout(r, 100));
      render(await api("/api/status"));
    }
  }
  ui.gripperClosed = false;
  act("/api/teach/start", { subtask, demonstrator: $("teach-demonstrator").value });
}
$("btn-teach-stop").addEventListener("click", () => act("/api/teach/stop"));
$("btn-teach-discard").addEventListener("click", () => act("/api/teach/discard"));
$("btn-teach-discard-live").addEventListener("click", () => act("/api/teach/discard"));
$("btn-teach-save").addEventListener("click", () => {
  const names = {};
  for (const input of $("teach-names").querySelectorAll("input")) names[input.dataset.suggested] = input.value.trim();
  act("/api/teach/save", { names: Object.keys(names).length ? names : null });
});

// ---------------------------------------------------------------------------------------- teleoperation

class Stick {
  // An on-screen joystick: x, y in [-1, 1] (y up); springs back to the centre when let go.
  constructor(canvas) {
    this.canvas = canvas;
    this.x = 0;
    this.y = 0;
    this.pointer = null;
    canvas.addEventListener("pointerdown", (e) => { this.pointer = e.pointerId; canvas.setPointerCapture(e.pointerId); this.move(e); });
    canvas.addEventListener("pointermove", (e) => { if (e.pointerId === this.pointer) this.move(e); });
    const release = (e) => { if (e.pointerId === this.pointer) { this.pointer = null; this.x = 0; this.y = 0; this.draw(); } };
    canvas.addEventListener("pointerup", release);
    canvas.addEventListener("pointercancel", release);
    this.draw();
  }

  move(e) {
    const r = this.canvas.getBoundingClientRect();
    const radius = r.width / 2 - 18;
    let dx = (e.clientX - r.left - r.width / 2) / radius;
    let dy = -(e.clientY - r.top - r.height / 2) / radius;
    const n = Math.hypot(dx, dy);
    if (n > 1) { dx /= n; dy /= n; }
    this.x = dx;
    this.y = dy;
    this.draw();
  }

  draw() {
    const c = this.canvas.getContext("2d");
    const w = this.canvas.width;
    const mid = w / 2;
    const radius = mid - 18;
    c.clearRect(0, 0, w, w);
    c.fillStyle = "#f1f5f9";
    c.strokeStyle = "#cbd5e1";
    c.lineWidth = 2;
    c.beginPath(); c.arc(mid, mid, mid - 2, 0, 2 * Math.PI); c.fill(); c.stroke();
    c.strokeStyle = "#e2e8f0";
    c.beginPath(); c.moveTo(mid, 10); c.lineTo(mid, w - 10); c.moveTo(10, mid); c.lineTo(w - 10, mid); c.stroke();
    const active = this.x !== 0 || this.y !== 0;
    c.fillStyle = active ? "#0f766e" : "#64748b";
    c.beginPath(); c.arc(mid + this.x * radius, mid - this.y * radius, 16, 0, 2 * Math.PI); c.fill();
  }
}

const teleop = {
  active: false,
  keys: new Set(),
  lastSent: 0,
  lastMoving: false,
  pads: {}, // previous button states per gamepad, for rising edges
  moveStick: new Stick($("stick-move")),
  liftStick: new Stick($("stick-lift")),
};

const KEY_AXES = {
  // key -> [axis, sign]; axes: vx vy vz (base frame: x forward, y left, z up), wx wy wz
  w: ["vx", 1], s: ["vx", -1], a: ["vy", 1], d: ["vy", -1], r: ["vz", 1], f: ["vz", -1],
  arrowleft: ["wz", 1], arrowright: ["wz", -1], arrowup: ["wy", -1], arrowdown: ["wy", 1], q: ["wx", 1], e: ["wx", -1],
};

function typingInField(e) {
  const t = e.target;
  return t && (t.tagName === "INPUT" || t.tagName === "SELECT" || t.tagName === "TEXTAREA");
}

window.addEventListener("keydown", (e) => {
  if (!teleop.active || typingInField(e)) return;
  const key = e.key.toLowerCase();
  if (KEY_AXES[key]) {
    teleop.keys.add(key);
    e.preventDefault();
  } else if (!e.repeat && key === " ") {
    toggleGripper();
    e.preventDefault();
  } else if (!e.repeat && (key === "m" || key === "enter")) {
    sendTeleop({ mark: true });
    e.preventDefault();
  } else if (!e.repeat && key === "x") {
    sendTeleop({ done: true });
  }
});
window.addEventListener("keyup", (e) => {
  teleop.keys.delete(e.key.toLowerCase());
  if (teleop.active && e.key === " " && !typingInField(e)) e.preventDefault(); // no click on a focused button
});
window.addEventListener("blur", () => teleop.keys.clear());

function speeds() {
  const pct = Number($("speed").value) / 100;
  return { lin: MAX_LINEAR * pct, ang: MAX_ANGULAR * pct };
}

function velocities() {
  const { lin, ang } = speeds();
  const v = { vx: 0, vy: 0, vz: 0, wx: 0, wy: 0, wz: 0 };
  for (const key of teleop.keys) {
    const [axis, sign] = KEY_AXES[key];
    v[axis] += sign;
  }
  v.vx += teleop.moveStick.y;
  v.vy -= teleop.moveStick.x;
  v.vz += teleop.liftStick.y;
  v.wz -= teleop.liftStick.x;
  const pad = pollGamepad();
  for (const axis of Object.keys(v)) v[axis] += pad[axis] || 0;
  const out = {};
  for (const [axis, value] of Object.entries(v)) {
    const limit = axis[0] === "v" ? lin : ang;
    const max = axis[0] === "v" ? MAX_LINEAR : MAX_ANGULAR;
    out[axis] = Math.round(Math.max(-max, Math.min(max, Math.max(-1, Math.min(1, value)) * limit)) * 10000) / 10000;
  }
  return out;
}

function pollGamepad() {
  const deadzone = (a) => (Math.abs(a) < 0.12 ? 0 : a);
  const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
  const label = $("gamepad");
  if (!pads.length) {
    label.textContent = "no gamepad: press a button on one to connect it";
    return {};
  }
  const pad = pads[0];
  label.textContent = `gamepad: ${pad.id} (left stick move, right stick up/down and turn, A gripper, B mark, LB/RB roll)`;
  const ax = (i) => deadzone(pad.axes[i] || 0);
  const pressed = (i) => Boolean(pad.buttons[i]?.pressed);
  const before = teleop.pads[pad.index] || [];
  const rising = (i) => pressed(i) && !before[i];
  if (teleop.active) {
    if (rising(0)) toggleGripper();
    if (rising(1)) sendTeleop({ mark: true });
  }
  teleop.pads[pad.index] = pad.buttons.map((b) => b.pressed);
  return {
    vx: -ax(1), vy: -ax(0), vz: -ax(3), wz: -ax(2),
    wx: (pressed(4) ? 1 : 0) - (pressed(5) ? 1 : 0),
    wy: (pressed(13) ? 1 : 0) - (pressed(12) ? 1 : 0),
  };
}

function toggleGripper() {
  ui.gripperClosed = !ui.gripperClosed;
  sendTeleop({ gripper: ui.gripperClosed ? "close" : "open" });
}

function sendTeleop(extra = {}) {
  const msg = { ...velocities(), ...extra };
  if (ui.ws && ui.ws.readyState === WebSocket.OPEN) {
    ui.ws.send(JSON.stringify({ type: "teleop", ...msg }));
  } else {
    api("/api/teach/teleop", msg).catch((e) => toast(e.message, true));
  }
  teleop.lastSent = performance.now();
  const moving = ["vx", "vy", "vz", "wx", "wy", "wz"].some((k) => msg[k] !== 0);
  teleop.lastMoving = moving;
  $("teleop-out").textContent = moving
    ? `v = (${msg.vx.toFixed(3)}, ${msg.vy.toFixed(3)}, ${msg.vz.toFixed(3)}) m/s  ω = (${msg.wx.toFixed(2)}, ${msg.wy.toFixed(2)}, ${msg.wz.toFixed(2)}) rad/s`
    : "still";
}

function teleopLoop(now) {
  if (teleop.active) {
    const v = velocities();
    const moving = Object.values(v).some((x) => x !== 0);
    if ((moving && now - teleop.lastSent >= TELEOP_PERIOD_MS) || (!moving && teleop.lastMoving)) sendTeleop();
  } else {
    teleop.keys.clear();
    pollGamepad();
  }
  requestAnimationFrame(teleopLoop);
}

$("btn-grip-open").addEventListener("click", () => { ui.gripperClosed = false; sendTeleop({ gripper: "open" }); });
$("btn-grip-close").addEventListener("click", () => { ui.gripperClosed = true; sendTeleop({ gripper: "close" }); });
$("btn-mark").addEventListener("click", () => sendTeleop({ mark: true }));
$("speed").addEventListener("input", showSpeed);

function showSpeed() {
  const { lin, ang } = speeds();
  $("speed-value").textContent = `${lin.toFixed(2)} m/s, ${ang.toFixed(2)} rad/s`;
}

// ---------------------------------------------------------------------------------------- camera

const camera = { frames: [], timer: null };

function nextFrame(delay) {
  clearTimeout(camera.timer);
  camera.timer = setTimeout(() => {
    $("camera").src = `/api/camera.jpg?token=${encodeURIComponent(ui.token)}&t=${Date.now()}`;
  }, delay);
}

$("camera").addEventListener("load", () => {
  $("camera-empty").hidden = true;
  const now = performance.now();
  camera.frames.push(now);
  camera.frames = camera.frames.filter((t) => now - t < 2000);
  $("camera-rate").textContent = `${(camera.frames.length / 2).toFixed(1)} fps`;
  nextFrame(CAMERA_PERIOD_MS);
});
$("camera").addEventListener("error", () => {
  $("camera-empty").hidden = false; // 204 before the first frame, or the server is away
  $("camera-rate").textContent = "";
  nextFrame(1000);
});

// ---------------------------------------------------------------------------------------- controls

$("btn-pause").addEventListener("click", () => act("/api/pause"));
$("btn-resume").addEventListener("click", () => act("/api/resume"));
$("btn-stop").addEventListener("click", () => act("/api/stop"));
$("btn-estop").addEventListener("click", () => act("/api/estop"));
$("btn-reset").addEventListener("click", () => act("/api/reset"));
$("btn-approve").addEventListener("click", () => act("/api/approve"));
$("btn-run-anyway").addEventListener("click", () => act("/api/approve_anyway"));

// ---------------------------------------------------------------------------------------- skills page

for (const tab of document.querySelectorAll(".tab[data-tab]")) {
  tab.addEventListener("click", () => showTab(tab.dataset.tab));
}

function showTab(name) {
  for (const tab of document.querySelectorAll(".tab[data-tab]")) {
    const on = tab.dataset.tab === name;
    tab.classList.toggle("active", on);
    tab.setAttribute("aria-selected", String(on));
  }
  $("view-run").hidden = name !== "run";
  $("view-skills").hidden = name !== "skills";
  if (name === "skills") loadSkills();
}

$("btn-skills-refresh").addEventListener("click", loadSkills);

async function loadSkills() {
  if ($("view-skills").hidden) return;
  const box = $("skills");
  let skills;
  try {
    skills = await api("/api/skills");
  } catch (e) {
    box.replaceChildren(Object.assign(document.createElement("p"), { className: "empty", textContent: e.message }));
    return;
  }
  if (!skills.length) {
    box.replaceChildren(Object.assign(document.createElement("p"), {
      className: "empty",
      textContent: "No skills taught yet. When a step fails, teach it by teleoperation; the skill appears here.",
    }));
    return;
  }
  box.replaceChildren(...skills.map(skillCard));
}

function skillCard(s) {
  const card = document.createElement("article");
  card.className = "skill";
  card.dataset.skill = s.name;
  const h = document.createElement("h3");
  h.textContent = s.name;
  const desc = document.createElement("div");
  desc.textContent = s.description || "";
  const dl = document.createElement("dl");
  const rows = [
    ["target", s.target],
    ["effects", (s.effects || []).join(", ") || "—"],
    ["created", (s.created || "").replace("T", " ").replace("+00:00", " UTC")],
    ["demo", `${s.samples} samples, ${s.duration_s} s`],
    ["sub-task", s.subtask || "—"],
  ];
  for (const [k, v] of rows) {
    const dt = document.createElement("dt");
    dt.textContent = k;
    const dd = document.createElement("dd");
    dd.textContent = v;
    dl.append(dt, dd);
  }
  const seqTitle = document.createElement("div");
  seqTitle.className = "muted small";
  seqTitle.textContent = "updated sequence";
  const seq = document.createElement("ol");
  for (const call of s.sequence || []) seq.append(Object.assign(document.createElement("li"), { textContent: call }));
  const img = document.createElement("img");
  img.loading = "lazy";
  img.alt = `${s.name}: demonstration vs DMP rollout`;
  img.src = `/api/skills/${encodeURIComponent(s.name)}/plot.png?token=${encodeURIComponent(ui.token)}&v=${encodeURIComponent(s.created)}`;
  card.append(h, desc, dl, seqTitle, seq, img);
  return card;
}

// ---------------------------------------------------------------------------------------- start

function start() {
  if (!ui.token) {
    askToken();
    return;
  }
  if (ui.ws) ui.ws.close();
  connect();
  refreshStatus();
  nextFrame(0);
}

ui.token = readToken();
showSpeed();
requestAnimationFrame(teleopLoop);
start();
