// The study page: instructions, then per question the scene alone, the two goals for a few seconds, the choice.
// Every answer is retried until the server acknowledges it (it is stored before the reply), so a server
// restart loses nothing; the server counts a repeated answer once.
"use strict";

const $ = (id) => document.getElementById(id);
const WORKER_ID = /^[A-Za-z0-9_.\-]{1,64}$/;
const RETRY_MS = 1000;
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

// fetch with retries on network errors and 5xx (server restarting); 4xx are returned to the caller.
async function request(url, options = {}) {
  for (let attempt = 0; ; attempt++) {
    try {
      const response = await fetch(url, options);
      if (response.status < 500) {
        if (attempt > 0) setStatus("");
        return { status: response.status, body: await response.json() };
      }
    } catch (error) { /* network error: the server is down or restarting */ }
    setStatus("Connection to the server lost; retrying until it is back (your earlier answers are saved)…", true);
    await sleep(RETRY_MS);
  }
}

function loadImage(img, url) {
  return new Promise((resolve, reject) => {
    img.onload = () => resolve();
    img.onerror = () => reject(new Error(`cannot load ${url}`));
    img.src = url;
  });
}

async function boot() {
  const { body } = await request("/api/study");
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

async function nextQuestion() {
  const { status, body } = await request(`/api/workers/${encodeURIComponent(worker)}/next`);
  if (status !== 200) { $("start-error").textContent = body.detail; showScreen("instructions-screen"); return; }
  showProgress(body.answered, body.total);
  if (body.done) {
    $("done-count").textContent = body.total;
    $("done-worker").textContent = worker;
    showScreen("done-screen");
    setState("done");
    return;
  }
  question = body.question;
  document.body.dataset.question = question.id;
  for (const side of ["left", "right"]) {
    $(`${side}-image`).hidden = true;
    $(`${side}-slot`).hidden = false;
    $(`${side}-slot`).textContent = "\u00a0";
    $(`choice-${side}`).disabled = true;
    $(`choice-${side}`).style.borderColor = "";
  }
  showScreen("question-screen");
  setState("loading");
  await Promise.all([loadImage($("initial-image"), question.initial), loadImage($("left-image"), question.left),
                     loadImage($("right-image"), question.right)]);
  setState("initial");
  await sleep(study.initial_seconds * 1000);
  for (const side of ["left", "right"]) { $(`${side}-slot`).hidden = true; $(`${side}-image`).hidden = false; }
  setState("display");
  await sleep(study.display_seconds * 1000);
  for (const side of ["left", "right"]) {
    $(`${side}-image`).hidden = true;
    $(`${side}-slot`).hidden = false;
    $(`${side}-slot`).textContent = side === "left" ? "left?" : "right?";
    $(`choice-${side}`).disabled = false;
  }
  choiceShownAt = performance.now();
  setState("choice");
}

async function choose(side) {
  if (document.body.dataset.state !== "choice") return;
  setState("saving");
  $("choice-left").disabled = $("choice-right").disabled = true;
  $(`choice-${side}`).style.borderColor = "#2d5fa8";
  const answer = { worker_id: worker, question_id: question.id, choice: side,
                   response_ms: Math.round(performance.now() - choiceShownAt) };
  const { status, body } = await request("/api/answers", {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(answer) });
  if (status === 200 || status === 409) {  // 409: answered before (the first answer counts)
    setStatus("");
    await nextQuestion();
  } else {
    setStatus(`The server refused the answer: ${body.detail}`, true);
  }
}

$("start").addEventListener("click", start);
$("worker-input").addEventListener("keydown", (event) => { if (event.key === "Enter") start(); });
$("choice-left").addEventListener("click", () => choose("left"));
$("choice-right").addEventListener("click", () => choose("right"));
document.addEventListener("keydown", (event) => {
  if (["ArrowLeft", "1"].includes(event.key)) choose("left");
  if (["ArrowRight", "2"].includes(event.key)) choose("right");
});
boot();
