"""Tiny sample sources in each exact on-disk format, made on the fly (tests and `affordhub demo`).

Every sample draws the same kind of scene: a grey table with a red, a green and a blue block, where
the red block slides to the right over the clip. That makes colour order (RGB vs BGR), layout
(H, W vs W, H) and frame order checkable, and the pictures meaningful in a demo.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

BACKGROUND = (90, 90, 90)
RED, GREEN, BLUE = (220, 30, 30), (30, 200, 40), (30, 40, 220)

SSV2_TEMPLATES = {  # real template / index pairs of labels.json
    "Pushing [something] from left to right": "93",
    "Holding [something] next to [something]": "19",
    "[Something] falling like a feather or paper": "134",
}


def draw_scene(height: int, width: int, t: int, num_frames: int, seed: int = 0) -> np.ndarray:
    """RGB (height, width, 3) uint8 frame `t` of a clip, drawn in the centred square of the frame.

    Green sits in the square's bottom-left corner, blue in its top-right corner, and the red block
    slides along the middle row from the left edge (t = 0) to the right edge (last frame), so a
    channel swap, a transposition or a frame-order mistake is detectable after centre cropping.
    """
    rng = np.random.default_rng(seed)
    image = np.empty((height, width, 3), np.uint8)
    image[:] = BACKGROUND
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    block, margin = side // 4, side // 16
    low, high = left + margin, left + side - margin - block
    red_x = int(round(low + (high - low) * t / max(1, num_frames - 1)))
    red_y = top + side // 2 - block // 2 + int(rng.integers(-margin // 2, margin // 2 + 1))
    image[red_y : red_y + block, red_x : red_x + block] = RED
    image[top + side - margin - block : top + side - margin, left + margin : left + margin + block] = GREEN
    image[top + margin : top + margin + block, left + side - margin - block : left + side - margin] = BLUE
    return image


def write_vp9_webm(path: Path, frames: np.ndarray, fps: int) -> None:
    """Encode (T, H, W, 3) uint8 RGB frames as a VP9 webm, as SSv2 ships them (yuv420p, constant quality)."""
    import av

    height, width = frames.shape[1:3]
    with av.open(str(path), "w", format="webm") as container:
        stream = container.add_stream("libvpx-vp9", rate=fps)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.options = {"crf": "30", "b:v": "0", "deadline": "realtime", "cpu-used": "8"}
        for frame in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def make_ssv2_sample(
    root: str | Path,
    num_videos: int = 6,
    layout: str = "20bn",
    broken: bool = False,
    seed: int = 0,
    num_frames: int = 16,
) -> Path:
    """Write an SSv2 root with `num_videos` real VP9 webm videos (12 fps, height 240, varying width).

    Ids 1..num_videos; the first two thirds are `train`, the next sixth `validation`, the rest `test`.
    `layout` "20bn" writes `annotations/something-something-v2-*.json`, "qualcomm" writes
    `labels/*.json` + `labels/test-answers.csv`. `broken` adds: a truncated video (id 9001) and a
    garbage file (id 9002), both annotated in train; a video with no annotation (9003); and a train
    annotation whose video is missing (9004). Returns `root`.
    """
    if layout not in ("20bn", "qualcomm"):
        raise ValueError(f"layout must be '20bn' or 'qualcomm', got {layout!r}")
    root = Path(root)
    videos = root / "20bn-something-something-v2"
    videos.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    templates = list(SSV2_TEMPLATES)
    splits: dict[str, list[dict]] = {"train": [], "validation": [], "test": []}
    answers = []
    n_train, n_val = int(round(num_videos * 2 / 3)), int(round(num_videos / 6))
    for index in range(num_videos):
        video_id = str(index + 1)
        width = int(rng.choice([320, 352, 428, 300]))
        frames = np.stack([draw_scene(240, width, t, num_frames, seed + index) for t in range(num_frames)])
        write_vp9_webm(videos / f"{video_id}.webm", frames, fps=12)
        template = templates[index % len(templates)]
        objects = ["a red block", "a green block"][: template.count("[")]
        label = template
        for obj in objects:
            label = label.replace("[something]", obj, 1).replace("[Something]", obj, 1)
        entry = {"id": video_id, "label": label.lower(), "template": template, "placeholders": objects}
        split = "train" if index < n_train else "validation" if index < n_train + n_val else "test"
        if split == "test":
            splits["test"].append({"id": video_id})
            answers.append(f"{video_id};{template.replace('[', '').replace(']', '')}")
        else:
            splits[split].append(entry)
    if broken:
        good = frames
        write_vp9_webm(videos / "9001.webm", good, fps=12)
        data = (videos / "9001.webm").read_bytes()
        (videos / "9001.webm").write_bytes(data[: len(data) // 8])
        (videos / "9002.webm").write_bytes(b"this is not a webm file" * 50)
        write_vp9_webm(videos / "9003.webm", good, fps=12)
        for video_id in ("9001", "9002", "9004"):
            splits["train"].append(
                {
                    "id": video_id,
                    "label": "pushing a red block from left to right",
                    "template": templates[0],
                    "placeholders": ["a red block"],
                }
            )
    labels = {template.replace("[", "").replace("]", ""): index for template, index in SSV2_TEMPLATES.items()}
    if layout == "20bn":
        ann = root / "annotations"
        ann.mkdir(exist_ok=True)
        (ann / "something-something-v2-labels.json").write_text(json.dumps(labels, indent=1))
        for split, entries in splits.items():
            (ann / f"something-something-v2-{split}.json").write_text(json.dumps(entries))
    else:
        ann = root / "labels"
        ann.mkdir(exist_ok=True)
        (ann / "labels.json").write_text(json.dumps(labels, indent=1))
        for split, entries in splits.items():
            (ann / f"{split}.json").write_text(json.dumps(entries))
        (ann / "test-answers.csv").write_text("\n".join(answers) + "\n")
    return root


def _val_small_image(raw_bgr: np.ndarray, inverted: bool) -> np.ndarray:
    """VAL's `smallify_npy.py` on one raw BGR frame: crop, BGR->RGB, 48x48, C,W,H flatten (+ its uint8 wrap bug)."""
    from skimage.transform import resize

    img = resize(raw_bgr[:, 50:530, ::-1], (48, 48), anti_aliasing=True) * 255
    img = img.astype(np.uint8)
    if inverted:  # the release script's `(img * 255).astype(np.uint8)` applied to uint8 data wraps around
        img = (img * 255).astype(np.uint8)
    return img.transpose([2, 1, 0]).flatten()


def make_berkeley_sample(
    root: str | Path,
    variant: str = "raw",
    num_files: int = 2,
    trajectories_per_file: int = 1,
    num_steps: int = 4,
    broken: bool = False,
    seed: int = 0,
) -> Path:
    """Write VAL `.npy` trajectory files (object arrays of trajectory dicts) in nested folders under `root`.

    variant "raw": `image_observation` / `hires_image_observation` (480, 640, 3) BGR; "small": the released
    (6912,) C,W,H RGB images; "small_inverted": the same with the uint8 wrap-around. Each trajectory has an
    empty observation entry at step 1 (VAL has those). `broken` adds a truncated file and a file holding a
    non-trajectory under `root/broken` (the tests add a hostile pickle there: `tests/hostile_inputs.py`).
    Returns `root`.
    """
    if variant not in ("raw", "small", "small_inverted"):
        raise ValueError(f"variant must be raw, small or small_inverted, got {variant!r}")
    root = Path(root)
    rng = np.random.default_rng(seed)
    for file_index in range(num_files):
        folder = root / ("fixed_pnp" if file_index % 2 == 0 else "play") / f"run{file_index}"
        folder.mkdir(parents=True, exist_ok=True)
        trajectories = []
        for traj_index in range(trajectories_per_file):
            observations, actions = [], []
            for step in range(num_steps):
                rgb = draw_scene(480, 640, step, num_steps, seed + file_index * 10 + traj_index)
                bgr = np.ascontiguousarray(rgb[:, :, ::-1])
                ee = np.array([0.5 + 0.01 * step, -0.1 * traj_index, 0.2], np.float64)
                obs = {
                    "observation": ee,
                    "desired_goal": ee,
                    "achieved_goal": ee,
                    "state_observation": ee,
                    "state_desired_goal": ee,
                    "state_achieved_goal": ee,
                }
                if variant == "raw":
                    obs["image_observation"] = bgr
                    obs["hires_image_observation"] = bgr
                else:
                    obs["image_observation"] = _val_small_image(bgr, inverted=variant == "small_inverted")
                observations.append({} if step == 1 else obs)
                actions.append(np.concatenate([rng.uniform(-1, 1, 3), [1.0 if step % 2 else -1.0]]))
            info = {"hand_distance": 0.1, "hand_success": 0.0}
            trajectories.append(
                {
                    "observations": observations,
                    "next_observations": observations[1:] + observations[-1:],
                    "actions": actions,
                    "rewards": [0.0] * num_steps,
                    "terminals": [False] * num_steps,
                    "agent_infos": [info] * num_steps,
                    "env_infos": [info] * num_steps,
                }
            )
        array = np.empty(len(trajectories), dtype=object)
        array[:] = trajectories
        np.save(
            folder / f"obj_{'fixed_pnp' if file_index % 2 == 0 else 'general'}_{file_index}.npy",
            array,
            allow_pickle=True,
        )
    if broken:
        bad = root / "broken"
        bad.mkdir(parents=True, exist_ok=True)
        good = next(root.rglob("obj_*.npy")).read_bytes()
        (bad / "truncated.npy").write_bytes(good[: len(good) // 3])
        junk = np.empty(1, dtype=object)
        junk[0] = "not a trajectory"
        np.save(bad / "not_a_trajectory.npy", junk, allow_pickle=True)
    return root


COSTAR_LABELS = [b"grab_blue", b"grab_green", b"grab_red", b"place_red_on_yellowgreen", b"move_to_home"]


def make_costar_sample(
    root: str | Path,
    num_success: int = 2,
    num_task_failure: int = 1,
    num_error_failure: int = 1,
    num_frames: int = 5,
    broken: bool = False,
    seed: int = 0,
    image_size: tuple[int, int] = (480, 640),
) -> Path:
    """Write CoSTAR v0.4 `.h5f` files with the real key set under `root/blocks_only/` (+ split txt files).

    Successes and task failures have `num_frames` JPEG frames; error failures have 0 frames (as many real
    ones do). `broken` adds a truncated success file and one whose JPEG bytes are garbage. Returns `root`.
    """
    import cv2

    root = Path(root)
    folder = root / "blocks_only"
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    height, width = image_size
    names = (
        [(f"2018-05-{10 + i:02d}-12-00-00_example{i:06d}.success.h5f", num_frames) for i in range(num_success)]
        + [
            (f"2018-06-{10 + i:02d}-12-00-00_example{100 + i:06d}.failure.h5f", num_frames)
            for i in range(num_task_failure)
        ]
        + [
            (f"2018-07-{10 + i:02d}-12-00-00_example{200 + i:06d}.error.failure.h5f", 0)
            for i in range(num_error_failure)
        ]
    )
    for file_index, (name, frames) in enumerate(names):
        images, depths = [], []
        for t in range(frames):
            rgb = draw_scene(height, width, t, frames, seed + file_index)
            # The collector swaps to BGR before cv2.imencode, which makes an ordinary (RGB) JPEG.
            images.append(
                cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 99])[1].tobytes()
            )
            depth_mm = np.full((height, width), 800 + t, np.int32)
            depth_bgr = np.stack([np.zeros_like(depth_mm), depth_mm % 256, depth_mm // 256], axis=-1).astype(np.uint8)
            depths.append(cv2.imencode(".png", depth_bgr)[1].tobytes())
        _write_costar_file(folder / name, images, depths, rng, frames)
    if broken:
        good = (folder / names[0][0]).read_bytes()
        (folder / "2018-08-01-12-00-00_example000900.success.h5f").write_bytes(good[: len(good) // 2])
        _write_costar_file(
            folder / "2018-08-02-12-00-00_example000901.success.h5f", [b"\xff\xd8not a jpeg"] * 3, [b""] * 3, rng, 3
        )
    successes = sorted(p.name for p in folder.glob("*.h5f") if "success" in p.name)
    for split in ("train", "val", "test"):
        chosen = successes if split == "train" else []
        lines = [f"~/.keras/datasets/costar_block_stacking_dataset_v0.4/blocks_only/{n}" for n in chosen]
        (folder / f"costar_block_stacking_dataset_v0.4_blocks_only_success_only_{split}_files.txt").write_text(
            "\n".join(lines) + "\n"
        )
    return root


def _write_costar_file(path: Path, images: list[bytes], depths: list[bytes], rng, frames: int) -> None:
    import h5py

    pose = np.zeros((frames, 7), np.float64)
    pose[:, 0] = np.linspace(0.4, 0.6, frames) if frames else []
    pose[:, 2] = 0.3
    pose[:, 6] = 1.0
    with h5py.File(path, "w") as data:
        data["image"] = np.asarray(images, dtype=bytes) if frames else np.asarray([], dtype="S1")
        data["depth_image"] = np.asarray(depths, dtype=bytes) if frames else np.asarray([], dtype="S1")
        data["type_image"] = np.asarray([b"jpeg"])
        data["type_depth_image"] = np.asarray([b"png"])
        data["secs"] = np.arange(frames, dtype=np.int64) + 1_526_000_000
        data["nsecs"] = (np.arange(frames, dtype=np.int64) * 100_000_000) % 1_000_000_000
        data["q"] = rng.uniform(-1, 1, (frames, 6))
        data["dq"] = rng.uniform(-0.1, 0.1, (frames, 6))
        for key in (
            "pose",
            "camera",
            "camera_rgb_optical_frame_pose",
            "camera_depth_optical_frame_pose",
            "object_pose",
        ):
            data[key] = pose
        data["object"] = np.asarray([b"none"] * frames, dtype=bytes) if frames else np.asarray([], dtype="S1")
        data["info"] = np.asarray([b"move_to_grasp"] * frames, dtype=bytes) if frames else np.asarray([], dtype="S1")
        data["gripper"] = np.linspace(0.055, 1.0, frames)
        data["label"] = (np.arange(frames) * 2 // max(1, frames)).astype(np.int64)
        data["goal_idx"] = np.full(frames, frames - 1, np.int64)
        data["labels_to_name"] = np.asarray(COSTAR_LABELS + [b"unused_%d" % i for i in range(41 - len(COSTAR_LABELS))])
        for prefix in ("rgb_info", "depth_info"):
            for key, width in (("D", 5), ("K", 9), ("R", 9), ("P", 12)):
                data[f"{prefix}_{key}"] = np.zeros((frames, width))
        data["rgb_info_distortion_model"] = (
            np.asarray([b"plumb_bob"] * frames, dtype=bytes) if frames else np.asarray([], dtype="S1")
        )
        data["depth_distortion_model"] = (
            np.asarray([b"plumb_bob"] * frames, dtype=bytes) if frames else np.asarray([], dtype="S1")
        )
        for key in ("rgb_info", "depth_info", "visualization_marker"):
            data[key] = np.zeros((0,))
        tf = json.dumps({"base_link": [0, 0, 0, 0, 0, 0, 1]}).encode()
        data["all_tf2_frames_as_yaml"] = (
            np.asarray([b"base_link: {}"] * frames, dtype=bytes) if frames else np.asarray([], dtype="S1")
        )
        data["all_tf2_frames_from_base_link_vec_quat_xyzxyzw_json"] = (
            np.asarray([tf] * frames, dtype=bytes) if frames else np.asarray([], dtype="S1")
        )
        data["log"] = np.bytes_(b"")
