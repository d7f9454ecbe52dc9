// MarineBlue twin GUI: polls /api/state, shows the images when they change,
// and posts the user's actions to /api/action. No libraries, no network
// beyond this server.
"use strict";

const $ = (id) => document.getElementById(id);
let state = null;
const shown = {};          // image name -> version on screen
let selectedClass = "light-square";
let activeTab = "vision-tab";
let answered = 0;          // actions answered (tests wait on it)

function showError(message) {
  const e = $("error");
  if (message) { e.textContent = message; e.hidden = false; }
  else { e.textContent = ""; e.hidden = true; }
}

async function act(action, fields = {}) {
  let body;
  try {
    const r = await fetch("/api/action", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ action, ...fields }),
    });
    body = await r.json();
  } catch (err) {
    showError("the server did not answer: " + err);
    answered++;
    return false;
  }
  showError(body.ok ? "" : body.error);
  await refresh();
  answered++;
  return body.ok;
}

function refreshImage(imgId, name) {
  if (!state || !state.images) return;
  const v = state.images[name];
  if (v === undefined || shown[imgId] === v) return;
  shown[imgId] = v;
  $(imgId).src = `/api/image/${name}?v=${v}`;
}

const FILES = "abcdefgh";
function drawBoard(game) {
  const svg = $("board");
  const s = 40, m = 10;
  let out = "";
  const last = game && game.last_move;
  for (let rank = 7; rank >= 0; rank--) {
    for (let file = 0; file < 8; file++) {
      const sq = FILES[file] + (rank + 1);
      const x = m + file * s, y = m + (7 - rank) * s;
      const light = (file + rank) % 2 === 1;
      let fill = light ? "#f0d9b5" : "#b58863";
      if (last && (last.from === sq || last.to === sq)) fill = light ? "#cdd26a" : "#aaa23a";
      out += `<rect class="square" data-square="${sq}" x="${x}" y="${y}" width="${s}" height="${s}" fill="${fill}"/>`;
      const p = game && game.board[rank * 8 + file];
      if (p) {
        const white = p === p.toUpperCase();
        out += `<g class="piece" data-square="${sq}" data-piece="${p}">` +
          `<circle cx="${x + s / 2}" cy="${y + s / 2}" r="15" fill="${white ? "#fafafa" : "#222"}" stroke="#000"/>` +
          `<text x="${x + s / 2}" y="${y + s / 2 + 5}" text-anchor="middle" font-size="15" font-weight="bold" fill="${white ? "#222" : "#fafafa"}">${p.toUpperCase()}</text></g>`;
      }
    }
  }
  for (let i = 0; i < 8; i++) {
    out += `<text x="${m + i * s + s / 2}" y="339" font-size="9" text-anchor="middle">${FILES[i]}</text>`;
    out += `<text x="3" y="${m + (7 - i) * s + s / 2 + 3}" font-size="9">${i + 1}</text>`;
  }
  if (!game) out += `<text x="170" y="175" text-anchor="middle" font-size="16" fill="#b91c1c">board cleared for robot calibration</text>`;
  svg.innerHTML = out;
}

function renderGame(game) {
  drawBoard(game);
  const moves = $("moves");
  if (!game) {
    $("game-status").textContent = "No game: the board is cleared for robot calibration. New game sets the pieces up.";
    moves.innerHTML = "";
    return;
  }
  const over = game.termination ? `game over: ${game.result} (${game.termination})` : `${game.turn} to move`;
  $("game-status").textContent = `${game.white} – ${game.black}; ${over}${game.playing ? " · playing" : ""}`;
  const items = game.moves.map((m) => {
    const n = Math.ceil(m.ply / 2) + (m.ply % 2 ? ". " : "… ");
    const placed = m.placement_error_mm != null ? `, placed within ${m.placement_error_mm.toFixed(1)} mm` : "";
    return `<li class="${m.by}" title="${m.by}${placed}">${n}${m.san}</li>`;
  });
  if (moves.dataset.count !== String(items.length)) {
    moves.innerHTML = items.join("");
    moves.dataset.count = String(items.length);
    moves.scrollTop = moves.scrollHeight;
  }
}

function renderArm(arm) {
  const body = $("servos").querySelector("tbody");
  const rows = arm.servos.map((s) => {
    const jog = [-arm.coarse_step_units, -arm.fine_step_units, arm.fine_step_units, arm.coarse_step_units]
      .map((d) => `<button class="jog" data-servo="${s.servo}" data-delta="${d}">${d > 0 ? "+" : ""}${d}</button>`).join("");
    return `<tr><td>${s.servo === 5 ? "5 (gripper)" : s.servo}</td><td class="num units" data-servo="${s.servo}">${s.units}</td>` +
      `<td class="num">${s.angle_deg.toFixed(1)}°</td><td class="num">${s.min_units}..${s.max_units}</td><td>${jog}</td></tr>`;
  });
  const html = rows.join("");
  if (body.dataset.html !== html) { body.innerHTML = html; body.dataset.html = html; }
  const g = arm.grasp_point;
  $("grasp").textContent = !g ? "" : g.square
    ? `Grasp point, as the calibration in use sees it: over ${g.square}, ${g.from_centre_mm.map((v) => (v >= 0 ? "+" : "") + v.toFixed(1)).join(", ")} mm from its centre, ${g.board_mm[2].toFixed(0)} mm high`
    : `Grasp point, as the calibration in use sees it: off the board at (${g.board_mm.map((v) => v.toFixed(0)).join(", ")}) mm`;
}

// What the loop says to a person at a real board, and its one question.
function renderDesk(desk) {
  if (!desk) return;
  const panel = $("desk-panel");
  panel.hidden = desk.said.length === 0 && !desk.question;
  const html = desk.said.slice().reverse().map((m) => `<li>${escapeHtml(m)}</li>`).join("");
  if ($("desk").dataset.html !== html) { $("desk").innerHTML = html; $("desk").dataset.html = html; }
  $("question").hidden = !desk.question;
  $("question-text").textContent = desk.question || "";
}

function renderEvents(events) {
  const ul = $("events");
  const last = events.length ? events[events.length - 1].seq : 0;
  if (ul.dataset.last === String(last)) return;
  ul.dataset.last = String(last);
  ul.innerHTML = events.slice().reverse().map((e) => `<li class="${e.level}">${escapeHtml(e.message)}</li>`).join("");
}

function escapeHtml(s) {
  return s.replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));
}

function renderVision(v) {
  const picker = $("class-picker");
  if (!picker.dataset.built) {
    picker.innerHTML = v.classes.map((c) =>
      `<label><input type="radio" name="class" value="${c.class}" ${c.class === selectedClass ? "checked" : ""}>` +
      `<span class="swatch" style="background: rgb(${c.rgb.join(",")})"></span> ${c.class}</label>`).join("");
    picker.dataset.built = "1";
    picker.addEventListener("change", (e) => { selectedClass = e.target.value; });
  }
  $("sample-count").textContent = `${v.samples.length} clicks`;
  const colour = Object.fromEntries(v.classes.map((c) => [c.class, c.rgb]));
  const img = $("cal-frame");
  const w = img.naturalWidth || 640, h = img.naturalHeight || 480;
  const marks = $("cal-marks");
  marks.setAttribute("viewBox", `0 0 ${w} ${h}`);
  marks.innerHTML = v.samples.map((s) =>
    `<circle cx="${s.x}" cy="${s.y}" r="5" fill="none" stroke-width="2" stroke="rgb(${colour[s.class].join(",")})"/>` +
    `<circle cx="${s.x}" cy="${s.y}" r="7" fill="none" stroke-width="1" stroke="#000"/>`).join("");
}

function renderRobot(r) {
  $("lengths").textContent = r.lengths_mm ? r.lengths_mm.map((l) => l.toFixed(1)).join(", ") + " mm" : "not measured";
  $("maps").textContent = r.maps_measured ? "measured" : "not measured";
  const body = $("corners").querySelector("tbody");
  const html = r.corners.map((c, k) =>
    `<tr><td>${c.square}</td><td><button class="go-near" data-corner="${k}">Go near ${c.square}</button></td>` +
    `<td><button class="record" data-corner="${k}">Record ${c.square}</button></td>` +
    `<td class="num corner-units">${c.units ? c.units.join(", ") : "not recorded"}</td></tr>`).join("");
  if (body.dataset.html !== html) { body.innerHTML = html; body.dataset.html = html; }
  $("reach-of").textContent = r.reach_of;
  const reach = $("reach");
  const cells = [];
  for (let rank = 7; rank >= 0; rank--) {
    for (let file = 0; file < 8; file++) {
      const q = r.reach[rank * 8 + file];
      const title = q.reachable ? `${q.square}: reachable, approach ${q.gamma_deg.toFixed(0)}°` : `${q.square}: ${q.why}`;
      cells.push(`<div class="cell ${q.reachable ? "ok" : "no"}" title="${title}">${q.square}</div>`);
    }
  }
  const rhtml = cells.join("");
  if (reach.dataset.html !== rhtml) { reach.innerHTML = rhtml; reach.dataset.html = rhtml; }
}

function renderReading(r) {
  const p = $("reading");
  if (!r) { p.textContent = ""; return; }
  p.textContent = r.ok ? `vision: ${r.occluded ? "occluded, " : ""}occupancy ${r.occupancy}` : `vision: ${r.error}`;
}

async function refresh() {
  try {
    const r = await fetch("/api/state");
    state = await r.json();
  } catch (err) {
    $("status").textContent = "server unreachable";
    return;
  }
  $("status").textContent = "";
  $("scene").textContent = state.scene;
  $("stage").textContent = state.stage === "game" ? "game" : "board cleared (robot calibration)";
  refreshImage("frame", "frame");
  refreshImage("classes", "classes");
  refreshImage("overlay", "overlay");
  refreshImage("cal-frame", "calibration-frame");
  refreshImage("cal-classes", "calibration-classes");
  refreshImage("cal-overlay", "calibration-overlay");
  renderReading(state.reading);
  renderGame(state.game);
  renderArm(state.arm);
  renderEvents(state.events);
  renderDesk(state.desk);
  renderVision(state.vision);
  renderRobot(state.robot);
}

function on(id, f) { $(id).addEventListener("click", f); }

on("btn-new", () => act("new-game", { robot_engine: $("engine").value, robot_color: $("robot-color").value, human: $("human").value }));
on("btn-play", () => act("play"));
document.querySelectorAll("#question button.piece").forEach((b) =>
  b.addEventListener("click", () => act("promotion", { piece: b.dataset.piece })));
on("btn-pause", () => act("pause"));
on("btn-step", () => act("step"));
on("btn-illegal", () => act("stage-illegal-move"));
on("btn-vision-frame", () => act("vision-frame"));
on("btn-vision-undo", () => act("vision-undo"));
on("btn-vision-clear", () => act("vision-clear"));
on("btn-vision-recompute", () => act("vision-recompute"));
on("btn-vision-auto", () => act("vision-auto"));
on("btn-vision-save", () => act("vision-save", { name: $("vision-path").value }));
on("btn-robot-clear", () => act("robot-clear-board"));
on("btn-robot-lengths", () => act("robot-measure-lengths"));
on("btn-robot-maps", () => act("robot-measure-maps"));
on("btn-robot-compute", () => act("robot-compute"));
on("btn-robot-save", () => act("robot-save", { name: $("robot-path").value }));
on("btn-grip-open", () => act("robot-gripper", { open: true }));
on("btn-grip-close", () => act("robot-gripper", { open: false }));
on("btn-park", () => act("robot-park"));

document.addEventListener("click", (e) => {
  const t = e.target;
  if (t.classList.contains("jog")) act("robot-jog", { servo: +t.dataset.servo, delta: +t.dataset.delta });
  else if (t.classList.contains("go-near")) act("robot-go-near", { corner: +t.dataset.corner });
  else if (t.classList.contains("record")) act("robot-record-corner", { corner: +t.dataset.corner });
  else if (t.classList.contains("tab")) {
    activeTab = t.dataset.tab;
    for (const b of document.querySelectorAll(".tab")) b.classList.toggle("active", b === t);
    for (const s of document.querySelectorAll(".tab-body")) s.hidden = s.id !== activeTab;
  }
});

$("cal-frame-box").addEventListener("click", (e) => {
  const img = $("cal-frame");
  if (!img.naturalWidth) { showError("take a calibration frame first"); return; }
  const box = img.getBoundingClientRect();
  const x = Math.floor((e.clientX - box.left) * img.naturalWidth / box.width);
  const y = Math.floor((e.clientY - box.top) * img.naturalHeight / box.height);
  act("vision-sample", { class: selectedClass, x, y });
});

// The teach mode's keys: servo up / down, Shift for the coarse step.
const KEYS = { q: [1, 1], a: [1, -1], w: [2, 1], s: [2, -1], e: [3, 1], d: [3, -1], r: [4, 1], f: [4, -1], t: [5, 1], g: [5, -1] };
document.addEventListener("keydown", (e) => {
  if (activeTab !== "robot-tab" || !state || e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
  const k = e.key.toLowerCase();
  if (KEYS[k]) {
    const [servo, sign] = KEYS[k];
    const step = e.shiftKey ? state.arm.coarse_step_units : state.arm.fine_step_units;
    act("robot-jog", { servo, delta: sign * step });
    e.preventDefault();
  } else if (k === "o") act("robot-gripper", { open: true });
  else if (k === "c") act("robot-gripper", { open: false });
});

setInterval(refresh, 500);
refresh();
