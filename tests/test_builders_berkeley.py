"""Berkeley VAL builder: raw BGR and released 48x48 C,W,H files, colour inversion, and pickle safety."""

import pickle

import numpy as np
import pytest
from hostile_inputs import write_hostile_npy
from test_builders_helpers import assert_scene_layout, episode_frames, open_dataset

from dataset_builders.berkeley import BerkeleyValOptions, BerkeleyValSource, decode_val_image
from dataset_builders.safe_pickle import UnsafePickleError, load_npy_restricted
from dataset_builders.samples import draw_scene, make_berkeley_sample
from dataset_builders.writer import ConvertOptions, convert


def val_args(**overrides):
    return BerkeleyValOptions(**overrides)


@pytest.fixture(scope="module")
def raw_root(tmp_path_factory):
    root = make_berkeley_sample(
        tmp_path_factory.mktemp("val") / "raw", variant="raw", num_files=2, num_steps=4, broken=True
    )
    write_hostile_npy(root / "broken" / "hostile.npy", root / "PWNED")
    return root


def test_raw_variant_bgr_state_action_and_skips(raw_root, tmp_path):
    report = convert(
        BerkeleyValSource(raw_root, val_args()), tmp_path / "out", ConvertOptions(progress=False, image_format="png")
    )
    assert report.episodes_written == 2
    assert report.frames_written == 2 * 3  # 4 steps, one empty observation entry each
    reasons = {entry["path"].rsplit("/", 1)[-1].split(" ")[0]: entry["reason"] for entry in report.skipped}
    assert set(reasons) == {"hostile.npy", "truncated.npy", "not_a_trajectory.npy"}
    assert "refusing" in reasons["hostile.npy"] and "--trust-pickle" in reasons["hostile.npy"]
    assert not (raw_root / "PWNED").exists()
    dataset = open_dataset(tmp_path / "out")
    features = dataset.meta.features
    assert features["observation.state"]["names"] == ["ee_x", "ee_y", "ee_z"]
    assert features["action"]["names"] == ["delta_x", "delta_y", "delta_z", "gripper"]
    frames = episode_frames(dataset, 0)
    assert_scene_layout(frames)  # BGR files came out RGB
    # state / action are the source values of the kept (non-empty) steps 0, 2, 3
    source_file = sorted(raw_root.rglob("obj_*.npy"))[0]
    trajectory = np.load(source_file, allow_pickle=True)[0]
    episode = dataset.meta.episodes[0]
    rows = [dataset[i] for i in range(episode["dataset_from_index"], episode["dataset_to_index"])]
    expected_actions = np.stack([trajectory["actions"][s] for s in (0, 2, 3)]).astype(np.float32)
    np.testing.assert_allclose(np.stack([r["action"].numpy() for r in rows]), expected_actions, rtol=1e-6)
    expected_state = np.stack([trajectory["observations"][s]["state_observation"] for s in (0, 2, 3)]).astype(
        np.float32
    )
    np.testing.assert_allclose(np.stack([r["observation.state"].numpy() for r in rows]), expected_state, rtol=1e-6)


def test_small_variant_cwh_layout_is_undone(tmp_path):
    root = make_berkeley_sample(tmp_path / "small", variant="small", num_files=1, num_steps=5)
    report = convert(
        BerkeleyValSource(root, val_args()),
        tmp_path / "out",
        ConvertOptions(progress=False, size=48, image_format="png"),
    )
    assert report.episodes_written == 1 and report.frames_written == 4
    frames = episode_frames(open_dataset(tmp_path / "out"), 0)
    assert frames.shape == (4, 48, 48, 3)
    assert_scene_layout(frames)  # a CHW-style decode would put blue bottom-left instead


def test_decode_val_image_variants_agree():
    rgb = draw_scene(480, 640, 0, 2)
    flat = np.ascontiguousarray(rgb[::10, ::10][:48, 8:56]).transpose(2, 1, 0).reshape(-1)  # C,W,H
    np.testing.assert_array_equal(decode_val_image(flat), rgb[::10, ::10][:48, 8:56])
    np.testing.assert_array_equal(decode_val_image(rgb[:, :, ::-1]), rgb)  # raw BGR
    wrapped = ((256 - flat.astype(np.int16)) % 256).astype(np.uint8)
    np.testing.assert_array_equal(decode_val_image(wrapped, inverted=True), rgb[::10, ::10][:48, 8:56])
    with pytest.raises(ValueError, match="shape"):
        decode_val_image(np.zeros(100, np.uint8))


def test_inverted_release_needs_the_option(tmp_path):
    root = make_berkeley_sample(tmp_path / "inv", variant="small_inverted", num_files=1, num_steps=3)
    plain = convert(
        BerkeleyValSource(root, val_args()),
        tmp_path / "plain",
        ConvertOptions(progress=False, size=48, image_format="png"),
    )
    fixed = convert(
        BerkeleyValSource(root, val_args(val_inverted=True)),
        tmp_path / "fixed",
        ConvertOptions(progress=False, size=48, image_format="png"),
    )
    assert plain.source_options["val_inverted"] is False and fixed.source_options["val_inverted"] is True
    assert_scene_layout(episode_frames(open_dataset(tmp_path / "fixed"), 0))
    with pytest.raises(AssertionError):
        assert_scene_layout(episode_frames(open_dataset(tmp_path / "plain"), 0))


def test_restricted_loader_refuses_code_and_reads_legacy_numpy_pickles(tmp_path):
    marker = tmp_path / "PWNED"
    hostile = write_hostile_npy(tmp_path / "hostile.npy", marker)
    with pytest.raises(UnsafePickleError, match="posix.system|os.system"):
        load_npy_restricted(hostile)
    assert not marker.exists()
    # NumPy 1.x wrote protocol-3 pickles that name `numpy.core`: build one and read it back.
    array = np.empty(1, dtype=object)
    array[0] = {"observations": [{"state_observation": np.arange(3.0)}], "actions": [np.ones(4)], "name": "x", "n": 3}
    legacy_pickle = pickle.dumps(array, protocol=3).replace(b"numpy._core", b"numpy.core")
    assert b"cnumpy.core.multiarray\n_reconstruct" in legacy_pickle
    with open(tmp_path / "legacy.npy", "wb") as handle:
        np.lib.format.write_array_header_1_0(handle, np.lib.format.header_data_from_array_1_0(array))
        handle.write(legacy_pickle)
    loaded = load_npy_restricted(tmp_path / "legacy.npy")
    np.testing.assert_array_equal(loaded[0]["observations"][0]["state_observation"], np.arange(3.0))
    assert loaded[0]["name"] == "x" and loaded[0]["n"] == 3
    plain = np.arange(6, dtype=np.float32).reshape(2, 3)
    np.save(tmp_path / "plain.npy", plain)
    np.testing.assert_array_equal(load_npy_restricted(tmp_path / "plain.npy"), plain)


def test_trust_pickle_uses_the_full_unpickler(tmp_path):
    (tmp_path / "src").mkdir()
    marker = tmp_path / "PWNED"
    write_hostile_npy(tmp_path / "src" / "hostile.npy", marker)
    with pytest.raises(Exception, match="refusing"):
        list(BerkeleyValSource(tmp_path / "src", val_args()).read_item("hostile.npy"))
    assert not marker.exists()
    # Only the explicit opt-in runs the file's code (os.system returns an int, not trajectories).
    with pytest.raises(Exception):
        list(BerkeleyValSource(tmp_path / "src", val_args(trust_pickle=True)).read_item("hostile.npy"))
    assert marker.exists()
