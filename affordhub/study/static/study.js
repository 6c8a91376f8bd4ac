// The study page: instructions, then per question the scene alone, the two goals for a few seconds, the choice.
// An answer is retried while the server is unreachable or restarting (it is stored before the reply), so a
// restart loses nothing and the server counts a repeated answer once. A refusal (4xx) or a server failure that
// persists is shown and not retried. The server decides what is shown: a question it served before (a reload)
// comes without its goals, and the worker only chooses.
"use strict";

const $ = (id) => document.getElementById(id);
const WORKER_ID = /^[A-Za-z0-9_.\-]{1,64}$/;
const RETRY_FIRST_MS = 1000;
const RETRY_MAX_MS = 10000;
const SERVER_ERROR_TRIES = 3;    // a 500 is a server bug, not a restart: give up after this many tries
const IMAGE_TRIES = 6;           // 1 + 2 + 4 + 8 + 10 s of waiting in all, then an error
const REDIRECT_SECONDS = 5;
const UNREACHABLE = new Set([502, 503, 504]);  // a proxy in front of a restarting server
let study = null;
let worker = null;
let question = null;
let choiceShownAt = 0;

function setState(state) { document.body.dataset.state = state; }
function showScreen(id) {
  for (const screen of ["instructions-screen", "question-screen", "done-screen"]) $(screen).hidden = screen !== id;
}
function setStatus(text, isError = false) { $("status").textContent = text; $("status").className = isError ? "error" : ""; }
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
const backoff = (attempt) => Math.min(RETRY_FIRST_MS * 2 ** attempt, RETRY_MAX_MS);

// The page stops here: the message stays on screen, nothing is retried.
function fail(message) {
  setState("error");
  setStatus("");
  $("page-error").textContent = message;
  $("page-error").hidden = false;
}

async function readDetail(response) {
  try {
    const body = await response.json();
    return { body, detail: typeof body.detail === "string" ? body.detail : response.statusText };
  } catch (error) {
    return { body: {}, detail: `${response.status} ${response.statusText}` };
  }
}

// fetch that waits out a server restart: network errors and 502-504 are retried with a growing pause (at most
// RETRY_MAX_MS); another 5xx a few times; a 4xx goes back to the caller at once as {status, body, detail}.
async function request(url, options = {}) {
  let serverErrors = 0;
  for (let attempt = 0; ; attempt++) {
    let response = null;
    try { response = await fetch(url, options); } catch (error) { /* the server is down or restarting */ }
    if (response && response.status < 500) {
      if (attempt > 0) setStatus("");
      return { status: response.status, ...(await readDetail(response)) };
    }
    if (response && !UNREACHABLE.has(response.status) && ++serverErrors >= SERVER_ERROR_TRIES) {
      const { detail } = await readDetail(response);
      throw new Error(`The server failed (${detail}). Your earlier answers are saved; reload the page later.`);
    }
    setStatus("Connection to the server lost; retrying until it is back (your earlier answers are saved)…", true);
    await sleep(backoff(attempt));
  }
}

function loadOnce(img, url) {
  return new Promise((resolve, reject) => {
    img.onload = () => resolve();
    img.onerror = () => reject(new Error(`cannot load ${url}`));
    img.src = url;
  });
}

// An image, retried with a growing pause (the message says so); an error after IMAGE_TRIES tries.
async function loadImage(img, url) {
  for (let attempt = 0; ; attempt++) {
    try {
      await loadOnce(img, attempt ? `${url}?try=${attempt}` : url);
      return;
    } catch (error) {
      if (attempt + 1 >= IMAGE_TRIES) throw new Error(`The images of this question cannot be loaded (${url}). ` +
                                                       "Your answers so far are saved; reload the page later.");
      const wait = backoff(attempt);
      setStatus(`An image did not load; trying again in ${Math.round(wait / 1000)} s…`, true);
      await sleep(wait);
    }
  }
}

async function boot() {
  const { status, body, detail } = await request("/api/study");
  if (status !== 200) { fail(`The study cannot be opened: ${detail}`); return; }
  study = body;
  $("instructions").textContent = study.instructions;
  $("display-seconds").textContent = study.display_seconds;
  $("question-count").textContent = study.total_questions;
  const fromUrl = new URLSearchParams(location.search).get("worker");
  if (fromUrl) $("worker-input").value = fromUrl;
  showScreen("instructions-screen");
  setState("instructions");
  $("worker-input").focus();
}

async function start() {
  const id = $("worker-input").value.trim();
  if (!WORKER_ID.test(id)) {
    $("start-error").textContent = "Enter your worker id (1-64 letters, digits, '_', '.' or '-').";
    return;
  }
  worker = id;
  const url = new URL(location.href);
  url.searchParams.set("worker", worker);
  history.replaceState(null, "", url);
  await nextQuestion();
}

function showProgress(answered, total) {
  $("progress-text").textContent = `Question ${Math.min(answered + 1, total)} of ${total}`;
  $("progress-bar").max = total;
  $("progress-bar").value = answered;
  document.body.dataset.answered = answered;
}

function showDone(body) {
  $("done-count").textContent = body.total;
  $("done-worker").textContent = worker;
  $("completion-code").textContent = body.completion_code;
  if (body.completion_url) {
    $("completion-link").href = body.completion_url;
    $("completion-redirect").hidden = false;
    setTimeout(() => location.assign(body.completion_url), REDIRECT_SECONDS * 1000);
  }
  showScreen("done-screen");
  setState("done");
}

function hideGoals(label) {
  for (const side of ["left", "right"]) {
    $(`${side}-image`).hidden = true;
    $(`${side}-slot`).hidden = false;
    $(`${side}-slot`).textContent = label ? `${side}?` : "\u00a0";
  }
}

function enableChoice() {
  hideGoals(true);
  for (const side of ["left", "right"]) $(`choice-${side}`).disabled = false;
  choiceShownAt = performance.now();
  setState("choice");
}

async function nextQuestion() {
  const { status, body, detail } = await request(`/api/workers/${encodeURIComponent(worker)}/next`);
  if (status !== 200) { $("start-error").textContent = detail; showScreen("instructions-screen"); setState("instructions"); return; }
  showProgress(body.answered, body.total);
  if (body.done) { showDone(body); return; }
  question = body.question;
  document.body.dataset.question = question.id;
  document.body.dataset.servedBefore = question.served_before;
  hideGoals(false);
  for (const side of ["left", "right"]) {
    $(`choice-${side}`).disabled = true;
    $(`choice-${side}`).style.borderColor = "";
  }
  showScreen("question-screen");
  setState("loading");
  setStatus("");
  const images = [loadImage($("initial-image"), question.initial)];
  if (!question.served_before) {
    images.push(loadImage($("left-image"), question.left), loadImage($("right-image"), question.right));
  }
  await Promise.all(images);
  setStatus("");
  if (question.served_before) {  // the goals were shown when this question was first served
    setStatus("This question was opened before, so its two images are not shown again: choose from what you saw.");
    enableChoice();
    return;
  }
  setState("initial");
  await sleep(study.initial_seconds * 1000);
  for (const side of ["left", "right"]) { $(`${side}-slot`).hidden = true; $(`${side}-image`).hidden = false; }
  setState("display");
  await sleep(study.display_seconds * 1000);
  enableChoice();
}

async function choose(side) {
  if (document.body.dataset.state !== "choice") return;
  setState("saving");
  $("choice-left").disabled = $("choice-right").disabled = true;
  $(`choice-${side}`).style.borderColor = "#2d5fa8";
  const answer = { worker_id: worker, question_id: question.id, choice: side,
                   response_ms: Math.round(performance.now() - choiceShownAt) };
  const { status, detail } = await request("/api/answers", {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(answer) });
  if (status === 200 || status === 409) {  // 409: answered before, or not the question served: ask again
    setStatus("");
    await nextQuestion();
  } else {
    fail(`The server refused the answer: ${detail}`);
  }
}

// Any error that ends a step (a failed server, images that never load) is shown, and the page stops.
const guarded = (step) => (...args) => step(...args).catch((error) => fail(error.message));

$("start").addEventListener("click", guarded(start));
$("worker-input").addEventListener("keydown", (event) => { if (event.key === "Enter") guarded(start)(); });
$("choice-left").addEventListener("click", guarded(() => choose("left")));
$("choice-right").addEventListener("click", guarded(() => choose("right")));
document.addEventListener("keydown", (event) => {
  if (["ArrowLeft", "1"].includes(event.key)) guarded(choose)("left");
  if (["ArrowRight", "2"].includes(event.key)) guarded(choose)("right");
});
guarded(boot)();
