"""The study web server (FastAPI): the study page, the answer API and the "try the model" page.

Routes (everything is served from this process; the pages load nothing from the internet):

    GET  /                              -> /study (with a study) or /app
    GET  /study?worker=ID               the study page          GET /app   the "try the model" page
    GET  /api/study                     instructions, timing, number of questions
    GET  /api/workers/{id}/next         progress and the worker's next unanswered question (their own order)
    POST /api/answers                   {worker_id, question_id, choice: left|right, response_ms}
    GET  /api/app/models, /api/app/scenes, /api/app/scenes/{id}.png
    POST /api/app/sample                multipart: model, num, seed, temperature, scene | image -> PNG grid

An answer is committed to `answers.sqlite` before the reply, so an acknowledged answer survives SIGKILL.
"""

from __future__ import annotations

import io
import random
import re
import sqlite3
import threading
import time
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from fastapi import FastAPI, File, Form, HTTPException, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field

from affordhub.study.manifest import Study, StudyError
from affordhub.study.models import ModelSpec, load_goal_model
from affordhub.study.store import AnswerStore

STATIC = Path(__file__).with_name("static")
WORKER_ID_PATTERN = r"^[A-Za-z0-9_.\-]{1,64}$"
MAX_UPLOAD_BYTES = 10 * 1024 * 1024
MAX_APP_GOALS = 16


class AnswerIn(BaseModel):
    """The body of `POST /api/answers`."""

    model_config = ConfigDict(extra="forbid")
    worker_id: str = Field(pattern=WORKER_ID_PATTERN)
    question_id: str = Field(max_length=64)
    choice: Literal["left", "right"]
    response_ms: int | None = Field(default=None, ge=0, le=24 * 3600 * 1000)


def worker_question_order(seed: int, worker_id: str, question_ids: list[str]) -> list[str]:
    """A worker's own question order: a shuffle seeded by (study seed, worker id)."""
    order = list(question_ids)
    random.Random(f"{seed}:{worker_id}").shuffle(order)
    return order


class GoalModels:
    """The models of the "try the model" page, loaded on first use and kept."""

    def __init__(self, specs: list[ModelSpec]):
        self.specs = {spec.name: spec for spec in specs}
        self._loaded: dict[str, object] = {}
        self._lock = threading.Lock()

    def get(self, name: str):
        """The loaded model `name`; HTTPException 404 if unknown, 500 if it cannot be loaded."""
        if name not in self.specs:
            raise HTTPException(404, f"unknown model {name!r}; known: {', '.join(self.specs)}")
        with self._lock:
            if name not in self._loaded:
                try:
                    self._loaded[name] = load_goal_model(self.specs[name].source)
                except ValueError as error:
                    raise HTTPException(500, f"model {name} cannot be loaded: {error}") from None
            return self._loaded[name]


def _one_line_errors(request: Request, error: RequestValidationError) -> JSONResponse:
    """422 with a readable `detail` ("body.choice: Input should be 'left' or 'right'") and the full list."""
    parts = ["{}: {}".format(".".join(str(p) for p in e["loc"]), e["msg"]) for e in error.errors()]
    return JSONResponse(status_code=422, content={"detail": "; ".join(parts), "errors": error.errors()})


def _png(pixels: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


def create_app(
    study: Study | None = None,
    app_models: list[ModelSpec] | None = None,
    app_scenes: list[tuple[str, np.ndarray]] | None = None,
    with_app: bool = True,
) -> FastAPI:
    """The web app: the study routes when `study` is given, and (`with_app`) the "try the model" page for
    `app_models` (default: the study's models) on `app_scenes` (default: the study's scenes)."""
    app = FastAPI(title="affordhub study", docs_url=None, redoc_url=None, openapi_url=None)
    app.add_exception_handler(RequestValidationError, _one_line_errors)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    def index(request: Request):
        target = "/study" if study else "/app"
        query = request.url.query
        return RedirectResponse(f"{target}?{query}" if query else target)

    if study is not None:
        _add_study_routes(app, study)
    if with_app:
        _add_app_routes(app, study, app_models, app_scenes)
    return app


def _add_app_routes(
    app: FastAPI,
    study: Study | None,
    app_models: list[ModelSpec] | None,
    app_scenes: list[tuple[str, np.ndarray]] | None,
) -> None:
    from PIL import Image

    if app_models is None:
        app_models = [ModelSpec(m["name"], m["source"]) for m in study.manifest["models"]] if study else []
    if app_scenes is None:
        app_scenes = []
        if study:
            for scene in study.manifest["scenes"]:
                with Image.open(study.root / scene["image"]) as image:
                    app_scenes.append((scene["origin"], np.asarray(image.convert("RGB"))))
    models = GoalModels(app_models)
    scenes = {f"s{i:03d}": (origin, pixels) for i, (origin, pixels) in enumerate(app_scenes)}

    @app.get("/app", include_in_schema=False)
    def app_page():
        return FileResponse(STATIC / "app.html")

    @app.get("/api/app/models")
    def list_models():
        return [{"name": name, "image_size": _declared_size(name, study)} for name in models.specs]

    @app.get("/api/app/scenes")
    def list_scenes():
        return [{"id": i, "origin": origin, "url": f"/api/app/scenes/{i}.png"} for i, (origin, _) in scenes.items()]

    @app.get("/api/app/scenes/{scene_id}.png")
    def scene_png(scene_id: str):
        if scene_id not in scenes:
            raise HTTPException(404, f"unknown scene {scene_id!r}")
        return Response(_png(scenes[scene_id][1]), media_type="image/png")

    @app.post("/api/app/sample")
    def sample(
        model: Annotated[str, Form()],
        num: Annotated[int, Form(ge=1, le=MAX_APP_GOALS)] = 8,
        seed: Annotated[int, Form(ge=0, lt=2**63)] = 0,
        temperature: Annotated[float, Form(gt=0, le=10)] = 1.0,
        scene: Annotated[str | None, Form()] = None,
        image: Annotated[UploadFile | None, File()] = None,
    ):
        import torch

        from affordhub.study.scenes import read_square_image
        from affordhub.utils.images import image_grid, to_float

        if (scene is None) == (image is None):
            raise HTTPException(400, "send exactly one of `scene` (a scene id) or `image` (an uploaded file)")
        goal_model = models.get(model)
        size = goal_model.image_size or (study.manifest["image_size"] if study else 64)
        if image is not None:
            data = image.file.read(MAX_UPLOAD_BYTES + 1)
            if len(data) > MAX_UPLOAD_BYTES:
                raise HTTPException(413, f"{image.filename}: larger than {MAX_UPLOAD_BYTES // 2**20} MiB")
            try:
                pixels = read_square_image(data, size)
            except ValueError as error:
                raise HTTPException(400, f"{image.filename}: {error}") from None
        else:
            if scene not in scenes:
                raise HTTPException(404, f"unknown scene {scene!r}")
            from affordhub.utils.images import center_crop_resize

            pixels = center_crop_resize(scenes[scene][1], size)
        started = time.perf_counter()
        inputs = to_float(pixels)[None]
        device = getattr(goal_model, "device", torch.device("cpu"))
        with torch.no_grad():
            goals = goal_model.sample_goals(
                inputs.to(device),
                num_samples=num,
                temperature=temperature,
                generator=torch.Generator(device).manual_seed(seed),
            )
        grid = image_grid(torch.cat([inputs, goals[0].cpu()])[None])
        return Response(
            _png(grid), media_type="image/png", headers={"X-Sample-Seconds": f"{time.perf_counter() - started:.2f}"}
        )


def _declared_size(name: str, study: Study | None) -> int | None:
    """The image size a study recorded for a model (shown before the model is loaded)."""
    if study:
        for entry in study.manifest["models"]:
            if entry["name"] == name:
                return entry["image_size"]
    return None


def _add_study_routes(app: FastAPI, study: Study) -> None:
    store = AnswerStore(study.answers_path)
    try:
        store.initialize()
    except sqlite3.DatabaseError as error:
        raise StudyError(f"{study.answers_path}: not a usable answers database ({error})") from None
    manifest = study.manifest
    questions = {q.id: q for q in study.questions}
    app.mount("/media/scenes", StaticFiles(directory=study.root / "scenes"), name="scenes")
    app.mount("/media/goals", StaticFiles(directory=study.root / "goals"), name="goals")

    def order_of(worker_id: str) -> list[str]:
        return store.worker_order(
            worker_id, lambda: worker_question_order(manifest["seed"], worker_id, list(questions))
        )

    def check_worker(worker_id: str) -> None:
        if not re.fullmatch(WORKER_ID_PATTERN, worker_id):
            raise HTTPException(422, f"worker id {worker_id!r}: use 1-64 letters, digits, '_', '.' or '-'")

    @app.get("/study", include_in_schema=False)
    def study_page():
        return FileResponse(STATIC / "study.html")

    @app.get("/api/study")
    def study_info():
        return {
            "instructions": manifest["instructions"],
            "initial_seconds": manifest["initial_seconds"],
            "display_seconds": manifest["display_seconds"],
            "total_questions": len(questions),
        }

    @app.get("/api/workers/{worker_id}/next")
    def next_question(worker_id: str):
        check_worker(worker_id)
        order = order_of(worker_id)
        answered = store.answered(worker_id)
        remaining = [q for q in order if q not in answered]
        progress = {"worker_id": worker_id, "answered": len(answered), "total": len(order), "done": not remaining}
        if not remaining:
            return progress
        q = questions[remaining[0]]
        return progress | {
            "question": {
                "id": q.id,
                "initial": f"/media/{study.scene_image(q.scene)}",
                "left": f"/media/{q.left_image}",
                "right": f"/media/{q.right_image}",
            }
        }

    @app.post("/api/answers")
    def answer(body: AnswerIn):
        q = questions.get(body.question_id)
        if q is None:
            raise HTTPException(404, f"unknown question {body.question_id!r}")
        order = order_of(body.worker_id)
        recorded, stored = store.record(body.worker_id, q.id, body.choice, q.model_on(body.choice), body.response_ms)
        if not recorded and stored != body.choice:
            raise HTTPException(
                409, f"worker {body.worker_id} already answered {q.id} with {stored!r}; the first answer counts"
            )
        return {"recorded": recorded, "answered": len(store.answered(body.worker_id)), "total": len(order)}
