// "Try the model": POST /api/app/sample with a picked scene or an uploaded image; shows the returned PNG grid.
"use strict";

const $ = (id) => document.getElementById(id);
let selectedScene = null;

function selectScene(id) {
  selectedScene = id;
  for (const img of $("scene-picker").querySelectorAll("img")) img.classList.toggle("selected", img.dataset.scene === id);
  if (id !== null) $("upload").value = "";
}

// GET a JSON list; an Error with the server's detail (or the status) when it is not one.
async function getJson(url) {
  const response = await fetch(url);
  const body = await response.json().catch(() => null);
  if (!response.ok || !Array.isArray(body)) throw new Error(`${url}: ${body?.detail ?? `${response.status} ${response.statusText}`}`);
  return body;
}

async function boot() {
  const [models, scenes] = await Promise.all([getJson("/api/app/models"), getJson("/api/app/scenes")]);
  for (const model of models) {
    const option = document.createElement("option");
    option.value = model.name;
    option.textContent = model.image_size ? `${model.name} (${model.image_size}×${model.image_size})` : model.name;
    $("model").append(option);
  }
  for (const scene of scenes) {
    const img = document.createElement("img");
    img.src = scene.url;
    img.alt = img.title = scene.origin;
    img.dataset.scene = scene.id;
    img.addEventListener("click", () => selectScene(scene.id));
    $("scene-picker").append(img);
  }
  if (scenes.length) selectScene(scenes[0].id);
  document.body.dataset.state = "ready";
}

async function sample() {
  const form = new FormData();
  form.append("model", $("model").value);
  form.append("num", $("num").value);
  form.append("seed", $("seed").value);
  form.append("temperature", $("temperature").value);
  if ($("upload").files.length) form.append("image", $("upload").files[0]);
  else if (selectedScene !== null) form.append("scene", selectedScene);
  $("app-error").textContent = "";
  $("sample").disabled = true;
  document.body.dataset.state = "sampling";
  try {
    const response = await fetch("/api/app/sample", { method: "POST", body: form });
    if (!response.ok) {
      const body = await response.json().catch(() => ({}));
      throw new Error(typeof body.detail === "string" ? body.detail : `${response.status} ${response.statusText}`);
    }
    const blob = await response.blob();
    const grid = $("grid");
    await new Promise((resolve, reject) => {
      grid.onload = resolve;
      grid.onerror = () => reject(new Error("the returned image cannot be shown"));
      grid.src = URL.createObjectURL(blob);
    });
    grid.style.width = `${Math.min(grid.naturalWidth * 3, 940)}px`;
    grid.hidden = false;
    $("timing").textContent = `${$("num").value} goals from ${$("model").value}, seed ${$("seed").value}, ` +
      `sampled in ${response.headers.get("X-Sample-Seconds")} s`;
    document.body.dataset.state = "done";
  } catch (error) {
    $("app-error").textContent = error.message;
    document.body.dataset.state = "error";
  } finally {
    $("sample").disabled = false;
  }
}

$("upload").addEventListener("change", () => { if ($("upload").files.length) selectScene(null); });
$("sample").addEventListener("click", sample);
boot().catch((error) => {
  $("app-error").textContent = `The page cannot start: ${error.message}. Reload it to try again.`;
  $("sample").disabled = true;
  document.body.dataset.state = "error";
});
