"""The study web server (FastAPI): the study page, the answer API and the "try the model" page.

Routes (everything is served from this process; the pages load nothing from the internet):

    GET  /                              -> /study (with a study) or /app
    GET  /study?worker=ID               the study page          GET /app   the "try the model" page
    GET  /api/study                     instructions, timing, number of questions
    GET  /api/workers/{id}/next         progress and the worker's next unanswered question (their own order);
                                        when all are answered, the worker's completion code (and redirect URL)
    POST /api/answers                   JSON {worker_id, question_id, choice: left|right, response_ms}
    GET  /api/app/models, /api/app/scenes, /api/app/scenes/{id}.png
    POST /api/app/sample                multipart: model, num, seed, temperature, scene | image -> PNG grid

An answer is committed to `answers.sqlite` before the reply, so an acknowledged answer survives SIGKILL. The
server accepts an answer only to the question it served that worker last (their order, one at a time), no sooner
than the scene and the goals could have been shown, and measures that time itself. A question served again (a
page reload) comes without its goals: the worker saw them once and only chooses.

Every malformed request gets a 4xx with a one-line `detail` that never repeats the input; request bodies are
capped (`BodyLimit`) before they are read into memory.
"""

from __future__ import annotations

import io
import json
import random
import re
import sqlite3
import threading
import time
from pathlib import Path
from typing import Annotated, Literal
from urllib.parse import quote

import numpy as np
from fastapi import FastAPI, File, Form, HTTPException, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.concurrency import run_in_threadpool

from affordhub.study.manifest import Study, StudyError
from affordhub.study.models import MAX_TEMPERATURE, MIN_TEMPERATURE, ModelSpec, load_goal_model
from affordhub.study.store import AnswerRefused, AnswerStore

STATIC = Path(__file__).with_name("static")
WORKER_ID_PATTERN = r"^[A-Za-z0-9_.\-]{1,64}$"
QUESTION_ID_PATTERN = r"^[A-Za-z0-9_]{1,64}$"
MAX_UPLOAD_BYTES = 10 * 1024 * 1024
MAX_FORM_OVERHEAD_BYTES = 64 * 1024  # the form fields and multipart framing around an upload
MAX_JSON_BODY_BYTES = 16 * 1024  # an answer is about 100 bytes
MAX_APP_GOALS = 16
TIMER_SLACK_S = 0.05  # a browser timer may fire this much early; an answer sooner than the protocol is refused
QUOTED_CHARS = 40


class AnswerIn(BaseModel):
    """The body of `POST /api/answers`."""

    model_config = ConfigDict(extra="forbid", strict=True)
    worker_id: str = Field(pattern=WORKER_ID_PATTERN)
    question_id: str = Field(pattern=QUESTION_ID_PATTERN)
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
            raise HTTPException(404, f"unknown model {quoted(name)}; known: {', '.join(self.specs)}")
        with self._lock:
            if name not in self._loaded:
                try:
                    self._loaded[name] = load_goal_model(self.specs[name].source)
                except ValueError as error:
                    raise HTTPException(500, f"model {name} cannot be loaded: {error}") from None
            return self._loaded[name]


def quoted(text: str) -> str:
    """`text` for an error message: ASCII-escaped, cut to QUOTED_CHARS characters (never the whole input)."""
    escaped = text.encode("ascii", "backslashreplace").decode("ascii")
    return repr(escaped if len(escaped) <= QUOTED_CHARS else escaped[:QUOTED_CHARS] + "...")


def validation_detail(errors: list[dict]) -> str:
    """One line naming each invalid field and why ("body.choice: Input should be 'left' or 'right'"), without
    the values sent: the fields' names are quoted (`quoted`), at most five errors are listed."""
    parts = []
    for error in errors[:5]:
        location = ".".join(str(p) if isinstance(p, int) else quoted(p).strip("'\"") for p in error["loc"])
        parts.append(f"{location}: {error['msg']}")
    more = f"; and {len(errors) - 5} more" if len(errors) > 5 else ""
    return "; ".join(parts) + more


def _one_line_errors(request: Request, error: RequestValidationError) -> JSONResponse:
    """422 with a readable `detail` that does not repeat the input."""
    return JSONResponse(status_code=422, content={"detail": validation_detail(error.errors())})


def _reject_json_constant(name: str):
    raise ValueError(f"{name} is not JSON")


async def read_json_model(request: Request, model: type[BaseModel]) -> BaseModel:
    """The request body as `model`: 415 unless it is `application/json`, 400 unless it is UTF-8 JSON without
    NaN / Infinity, a lone surrogate or deep nesting, 422 naming the invalid fields."""
    media_type = request.headers.get("content-type", "").partition(";")[0].strip().lower()
    if media_type != "application/json":
        raise HTTPException(415, "send the body as JSON (Content-Type: application/json)")
    try:
        text = (await request.body()).decode("utf-8")
    except UnicodeDecodeError:
        raise HTTPException(400, "the body is not UTF-8 text") from None
    try:
        value = json.loads(text, parse_constant=_reject_json_constant)
    except RecursionError:
        raise HTTPException(400, "the body is nested too deeply") from None
    except ValueError as error:  # json.JSONDecodeError's message names the position, not the text
        raise HTTPException(400, f"the body is not valid JSON ({str(error).partition(':')[0]})") from None
    try:
        json.dumps(value, ensure_ascii=False).encode("utf-8")
    except UnicodeEncodeError:
        raise HTTPException(400, "the body holds a lone surrogate escape (such as \\ud800): not text") from None
    try:
        return model.model_validate(value)
    except ValidationError as error:
        raise HTTPException(422, validation_detail(error.errors())) from None


class BodyLimit:
    """ASGI middleware: a request whose body is larger than its route's limit gets 413 before more than the
    limit is read (the declared Content-Length is checked first, then the bytes as they arrive). The body is
    passed on to the app as read, so nothing larger than a limit is ever held."""

    def __init__(self, app, limits: dict[str, int], default_limit: int):
        self.app, self.limits, self.default_limit = app, limits, default_limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limits.get(scope["path"], self.default_limit)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            await self._too_large(scope, receive, send, limit)
            return
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return  # the client went away
            chunks.append(message.get("body", b""))
            size += len(chunks[-1])
            if size > limit:
                await self._too_large(scope, receive, send, limit)
                return
            if not message.get("more_body"):
                break
        body, replayed = b"".join(chunks), False

        async def replay():
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}

        await self.app(scope, replay, send)

    @staticmethod
    async def _too_large(scope, receive, send, limit: int) -> None:
        detail = f"request body larger than {limit // 1024} KiB"
        await JSONResponse(status_code=413, content={"detail": detail}, headers={"Connection": "close"})(
            scope, receive, send
        )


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
    completion_url: str | None = None,
) -> FastAPI:
    """The web app: the study routes when `study` is given, and (`with_app`) the "try the model" page for
    `app_models` (default: the study's models) on `app_scenes` (default: the study's scenes).

    `completion_url`: where a worker who answered every question is sent (a crowd platform's completion
    link), with `{code}` and `{worker}` replaced by the worker's completion code and id."""
    app = FastAPI(title="affordhub study", docs_url=None, redoc_url=None, openapi_url=None)
    app.add_exception_handler(RequestValidationError, _one_line_errors)
    app.add_middleware(
        BodyLimit,
        limits={"/api/app/sample": MAX_UPLOAD_BYTES + MAX_FORM_OVERHEAD_BYTES},
        default_limit=MAX_JSON_BODY_BYTES,
    )
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    def index(request: Request):
        target = "/study" if study else "/app"
        query = request.url.query
        return RedirectResponse(f"{target}?{query}" if query else target)

    if study is not None:
        _add_study_routes(app, study, completion_url)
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
            raise HTTPException(404, f"unknown scene {quoted(scene_id)}")
        return Response(_png(scenes[scene_id][1]), media_type="image/png")

    @app.post("/api/app/sample")
    def sample(
        model: Annotated[str, Form()],
        num: Annotated[int, Form(ge=1, le=MAX_APP_GOALS)] = 8,
        seed: Annotated[int, Form(ge=0, lt=2**63)] = 0,
        temperature: Annotated[float, Form(ge=MIN_TEMPERATURE, le=MAX_TEMPERATURE, allow_inf_nan=False)] = 1.0,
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
                raise HTTPException(413, f"{quoted(image.filename or '')}: larger than {MAX_UPLOAD_BYTES // 2**20} MiB")
            try:
                pixels = read_square_image(data, size)
            except ValueError as error:
                raise HTTPException(400, f"{(image.filename or '')[:QUOTED_CHARS]}: {error}") from None
        else:
            if scene not in scenes:
                raise HTTPException(404, f"unknown scene {quoted(scene)}")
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


def completion_link(template: str, code: str, worker_id: str) -> str:
    """The crowd platform's completion URL with `{code}` and `{worker}` filled in (URL-quoted)."""
    return template.replace("{code}", quote(code, safe="")).replace("{worker}", quote(worker_id, safe=""))


def _add_study_routes(app: FastAPI, study: Study, completion_url: str | None) -> None:
    store = AnswerStore(study.answers_path)
    try:
        store.initialize()
    except sqlite3.DatabaseError as error:
        raise StudyError(f"{study.answers_path}: not a usable answers database ({error})") from None
    manifest = study.manifest
    questions = {q.id: q for q in study.questions}
    shortest_answer_s = max(0.0, manifest["initial_seconds"] + manifest["display_seconds"] - TIMER_SLACK_S)
    app.mount("/media/scenes", StaticFiles(directory=study.root / "scenes"), name="scenes")
    app.mount("/media/goals", StaticFiles(directory=study.root / "goals"), name="goals")

    def order_of(worker_id: str) -> list[str]:
        return store.worker_order(
            worker_id, lambda: worker_question_order(manifest["seed"], worker_id, list(questions))
        )

    def check_worker(worker_id: str) -> None:
        if not re.fullmatch(WORKER_ID_PATTERN, worker_id):
            raise HTTPException(422, "worker id: use 1-64 letters, digits, '_', '.' or '-'")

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
        served = store.serve_next(worker_id, order)
        progress = {"worker_id": worker_id, "answered": served.answered, "total": len(order), "done": served.done}
        if served.done:
            code = store.completion_code(worker_id)
            progress["completion_code"] = code
            if completion_url:
                progress["completion_url"] = completion_link(completion_url, code, worker_id)
            return progress
        q = questions[served.question_id]
        question = {"id": q.id, "initial": f"/media/{study.scene_image(q.scene)}", "served_before": served.times > 1}
        if served.times == 1:  # the goals are shown once; a reload goes straight to the choice
            question |= {"left": f"/media/{q.left_image}", "right": f"/media/{q.right_image}"}
        return progress | {"question": question}

    @app.post("/api/answers")
    async def answer(request: Request):
        body = await read_json_model(request, AnswerIn)
        return await run_in_threadpool(record_answer, body)

    def record_answer(body: AnswerIn) -> dict:
        q = questions.get(body.question_id)
        if q is None:
            raise HTTPException(404, f"unknown question {body.question_id!r}")
        order = order_of(body.worker_id)
        try:
            recorded, stored = store.record(
                body.worker_id,
                q.id,
                body.choice,
                q.model_on(body.choice),
                body.response_ms,
                order=order,
                shortest_answer_s=shortest_answer_s,
            )
        except AnswerRefused as error:
            raise HTTPException(409, str(error)) from None
        if not recorded and stored != body.choice:
            raise HTTPException(
                409, f"worker {body.worker_id} already answered {q.id} with {stored!r}; the first answer counts"
            )
        return {"recorded": recorded, "answered": len(store.answered(body.worker_id)), "total": len(order)}
