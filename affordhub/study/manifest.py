"""The study folder: `study.json` (what every worker sees), `scenes/`, `goals/`, `answers.sqlite`.

STUDY/
  study.json        models, scenes, questions (left/right model and image), timing, instructions
  scenes/s000.png   the initial images
  goals/q0000_left.png, goals/q0000_right.png   goals sampled once at creation
  answers.sqlite    the workers' answers (written by `affordhub study serve`)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from affordhub.errors import AffordhubError

MANIFEST_NAME = "study.json"
ANSWERS_NAME = "answers.sqlite"
FORMAT = "affordhub-study"
FORMAT_VERSION = 1
SIDES = ("left", "right")
NOISE_MODEL = "noise"  # the side of an attention check that shows pure noise

DEFAULT_INSTRUCTIONS = (
    "You will see a scene on the left, then two images on the right for a few seconds. Each of the two right "
    "images is meant to show the same scene after someone moved or manipulated its objects. Choose the one that "
    "is the more plausible manipulation of the objects in the left image: click it, or press the left / right "
    "arrow key (or 1 / 2). There is no right answer for most questions; go with your first impression."
)


class StudyError(AffordhubError, ValueError):
    """A study folder that cannot be used; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Question:
    """One screen: an initial image and two goals. `expected` is set on attention checks only."""

    id: str
    kind: str  # "pair" or "attention"
    scene: str
    left_model: str
    left_image: str
    right_model: str
    right_image: str
    expected: str | None = None

    def model_on(self, side: str) -> str:
        """The model whose goal is shown on `side` ("left" or "right")."""
        return self.left_model if side == "left" else self.right_model

    def to_dict(self) -> dict:
        """JSON form, as stored in `study.json`."""
        entry = {
            "id": self.id,
            "kind": self.kind,
            "scene": self.scene,
            "left": {"model": self.left_model, "image": self.left_image},
            "right": {"model": self.right_model, "image": self.right_image},
        }
        if self.expected is not None:
            entry["expected"] = self.expected
        return entry

    @classmethod
    def from_dict(cls, entry: dict) -> Question:
        """Inverse of `to_dict`."""
        return cls(
            entry["id"],
            entry["kind"],
            entry["scene"],
            entry["left"]["model"],
            entry["left"]["image"],
            entry["right"]["model"],
            entry["right"]["image"],
            entry.get("expected"),
        )


@dataclass
class Study:
    """A study folder opened for serving or reporting."""

    root: Path
    manifest: dict

    @classmethod
    def open(cls, root: str | Path) -> Study:
        """Read and check `root/study.json`; raises StudyError naming the file."""
        root = Path(root)
        path = root / MANIFEST_NAME
        if not root.is_dir():
            raise StudyError(f"{root}: no such study folder (make one with `affordhub study create`)")
        try:
            manifest = json.loads(path.read_text())
        except FileNotFoundError:
            raise StudyError(f"{path}: file not found (not a study folder made by `affordhub study create`)") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise StudyError(f"{path}: not valid JSON ({error})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise StudyError(f"{path}: not an affordhub study manifest (format {FORMAT!r} expected)")
        if manifest.get("version") != FORMAT_VERSION:
            raise StudyError(
                f"{path}: study format version {manifest.get('version')!r}, this affordhub reads {FORMAT_VERSION}"
            )
        study = cls(root, manifest)
        try:
            questions = study.questions
            scenes = {s["id"] for s in manifest["scenes"]}
            for q in questions:
                for image in (q.left_image, q.right_image):
                    if not (root / image).is_file():
                        raise StudyError(f"{root / image}: file not found (question {q.id})")
                if q.scene not in scenes:
                    raise StudyError(f"{path}: question {q.id} refers to unknown scene {q.scene!r}")
        except (KeyError, TypeError) as error:
            raise StudyError(f"{path}: malformed manifest (missing or wrong field {error})") from None
        return study

    @property
    def answers_path(self) -> Path:
        """The SQLite file holding the answers."""
        return self.root / ANSWERS_NAME

    @property
    def questions(self) -> list[Question]:
        """Every question, attention checks included, in creation order."""
        return [Question.from_dict(q) for q in self.manifest["questions"]]

    @property
    def model_names(self) -> list[str]:
        """The compared models, in the order given at creation."""
        return [m["name"] for m in self.manifest["models"]]

    def scene_image(self, scene_id: str) -> str:
        """Path (relative to the study folder) of a scene's initial image."""
        for scene in self.manifest["scenes"]:
            if scene["id"] == scene_id:
                return scene["image"]
        raise KeyError(scene_id)
