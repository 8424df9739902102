"""cluster.outputs.checkpoint: round trips, keep-K, atomicity under interruption, and bad files."""

from __future__ import annotations

import json
import os
import pickle
import zipfile

import numpy as np
import pytest
import torch

from cluster.outputs import checkpoint as ckpt
from cluster.outputs.checkpoint import (
    CheckpointError,
    CheckpointSchedule,
    checkpoint_info,
    checkpoint_path,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    save_checkpoint,
    set_aside_newer,
)

torch.set_num_threads(1)


def _training_like_state(seed: int = 0) -> dict:
    """What a driver stores: torch state dicts, an optimizer, numpy normalizer stats, RNG states, counters."""
    gen = torch.Generator().manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    loss = net(torch.randn(16, 4, generator=gen)).pow(2).mean()
    loss.backward()
    opt.step()
    rng = np.random.default_rng(seed)
    rng.random(3)
    return {
        "learner": {"net": net.state_dict(), "opt": opt.state_dict()},
        "normalizer": {"mean": np.arange(4, dtype=np.float64), "var": np.ones(4, np.float32),
                       "count": np.int64(7)},
        "rng": {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()},
        "flags": np.array([True, False]),
        "zero_d": np.array(3.5),
        "read_only": np.frombuffer(b"\x01\x02\x03\x04", dtype=np.uint8),
        "pair": (1, "two"),
        "counters": {"total_steps": 4096, "iterations": 2, "episodes": 5},
        "config": {"name": "t", "algo": {"name": "trpo", "max_kl": 0.01}},
        "replay": {"obs": np.random.default_rng(1).standard_normal((50, 3)).astype(np.float32)[:, ::2]},
    }, net, opt, rng


def test_round_trip_restores_tensors_numpy_rng_and_optimizer(tmp_path):
    state, net, opt, rng = _training_like_state()
    path = save_checkpoint(tmp_path, 2, state)
    assert path == checkpoint_path(tmp_path, 2) == tmp_path / "checkpoints" / "ckpt_000002.pt"
    back = load_checkpoint(path)

    for k, v in net.state_dict().items():
        assert torch.equal(back["learner"]["net"][k], v)
    net2 = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    net2.load_state_dict(back["learner"]["net"])
    opt2 = torch.optim.Adam(net2.parameters(), lr=1e-3)
    opt2.load_state_dict(back["learner"]["opt"])  # Adam's betas tuple, step counts, moments survive
    assert opt2.state_dict()["param_groups"][0]["betas"] == (0.9, 0.999)

    norm = back["normalizer"]
    assert isinstance(norm["mean"], np.ndarray) and norm["mean"].dtype == np.float64
    np.testing.assert_array_equal(norm["mean"], np.arange(4.0))
    assert norm["var"].dtype == np.float32 and norm["count"] == 7 and isinstance(norm["count"], int)
    assert back["flags"].dtype == bool and back["flags"].tolist() == [True, False]
    assert back["pair"] == (1, "two")
    assert back["zero_d"].shape == () and float(back["zero_d"]) == 3.5  # 0-d stays 0-d
    assert back["read_only"].tolist() == [1, 2, 3, 4]
    np.testing.assert_array_equal(back["replay"]["obs"], state["replay"]["obs"])  # non-contiguous input

    restored = np.random.default_rng()
    restored.bit_generator.state = back["rng"]["numpy"]
    np.testing.assert_array_equal(restored.random(5), rng.random(5))
    assert torch.equal(back["rng"]["torch"], state["rng"]["torch"])


def test_file_loads_with_weights_only_and_has_the_format_marker(tmp_path):
    path = save_checkpoint(tmp_path, 0, {"x": 1})
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == ckpt.FORMAT_MARKER and raw["format_version"] == ckpt.FORMAT_VERSION
    assert raw["iteration"] == 0 and raw["state"] == {"x": 1}


def test_sidecar_json_describes_the_checkpoint(tmp_path):
    state, *_ = _training_like_state()
    path = save_checkpoint(tmp_path, 12, state)
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["iteration"] == 12 and side["format_version"] == ckpt.FORMAT_VERSION
    assert side["bytes"] == path.stat().st_size and side["file"] == "ckpt_000012.pt"
    assert side["counters"] == state["counters"] and side["config"] == state["config"]
    info = checkpoint_info(tmp_path)
    assert info["iteration"] == 12 and info["path"] == path


def test_keeps_the_newest_k_and_finds_the_latest(tmp_path):
    assert latest_checkpoint(tmp_path) is None and list_checkpoints(tmp_path / "none") == []
    for it in (1, 2, 3, 10, 11):
        save_checkpoint(tmp_path, it, {"it": it}, keep=3)
    names = [p.name for p in list_checkpoints(tmp_path)]
    assert names == ["ckpt_000003.pt", "ckpt_000010.pt", "ckpt_000011.pt"]  # numeric, not string, order
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.json")) == [
        "ckpt_000003.json", "ckpt_000010.json", "ckpt_000011.json"]
    assert latest_checkpoint(tmp_path).name == "ckpt_000011.pt"
    # the run folder, its checkpoints/ folder and the file itself all resolve
    assert load_checkpoint(tmp_path)["it"] == 11
    assert load_checkpoint(tmp_path / "checkpoints")["it"] == 11
    assert load_checkpoint(tmp_path / "checkpoints" / "ckpt_000003.pt")["it"] == 3


def test_resuming_an_older_checkpoint_sets_the_newer_ones_aside(tmp_path):
    for it in (10, 20, 30):
        save_checkpoint(tmp_path, it, {"it": it}, keep=3)
    assert set_aside_newer(tmp_path, 30) is None  # resuming the newest: nothing to move
    moved = set_aside_newer(tmp_path, 10)
    assert moved is not None and moved.parent == tmp_path / "checkpoints"
    assert sorted(p.name for p in moved.iterdir()) == [
        "ckpt_000020.json", "ckpt_000020.pt", "ckpt_000030.json", "ckpt_000030.pt"]  # kept, not deleted
    # the resumed branch's own checkpoints are now the newest, and pruning keeps them
    for it in (11, 12, 13):
        save_checkpoint(tmp_path, it, {"it": it}, keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["ckpt_000012.pt", "ckpt_000013.pt"]
    assert load_checkpoint(tmp_path)["it"] == 13
    assert load_checkpoint(moved / "ckpt_000030.pt")["it"] == 30  # the abandoned branch still loads


def test_the_schedule_says_when_a_checkpoint_is_due_and_writes_it(tmp_path):
    every = CheckpointSchedule(tmp_path, every=2, every_minutes=0, keep=1)
    assert [every.due(i) for i in (1, 2, 3, 4)] == [False, True, False, True]
    every.saved_at -= 3600.0  # every_minutes 0: time does not count
    assert not every.due(3)
    timed = CheckpointSchedule(tmp_path, every=0, every_minutes=1.0, keep=1)
    assert not timed.due(1)
    timed.saved_at -= 61.0  # as if a minute had passed since the start
    assert timed.due(1)
    assert timed.save(1, {"x": 1}) == checkpoint_path(tmp_path, 1)
    assert not timed.due(2)  # the minute starts again at the write
    timed.save(2, {"x": 2})
    assert list_checkpoints(tmp_path) == [checkpoint_path(tmp_path, 2)]  # keep=1


def test_saving_the_same_iteration_again_replaces_it(tmp_path):
    save_checkpoint(tmp_path, 5, {"v": 1})
    save_checkpoint(tmp_path, 5, {"v": 2})
    assert load_checkpoint(tmp_path) == {"v": 2} and len(list_checkpoints(tmp_path)) == 1


def test_interrupt_during_write_leaves_previous_checkpoint_and_no_partial_file(tmp_path, monkeypatch):
    save_checkpoint(tmp_path, 1, {"v": 1})
    real_save = torch.save

    def save_then_interrupt(obj, f, *args, **kwargs):
        real_save(obj, f, *args, **kwargs)
        f.truncate(f.tell() // 2)  # half of the bytes are on disk when Ctrl-C arrives
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", save_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path, 2, {"v": 2})
    monkeypatch.undo()
    files = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert files == ["ckpt_000001.json", "ckpt_000001.pt"], files
    assert load_checkpoint(tmp_path) == {"v": 1}


def test_stale_temp_files_of_a_killed_writer_are_cleaned_up(tmp_path):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    stale = folder / ".ckpt_000004.pt.abc123.tmp"
    stale.write_bytes(b"half")
    save_checkpoint(tmp_path, 5, {"v": 5})
    assert not stale.exists()
    assert latest_checkpoint(tmp_path).name == "ckpt_000005.pt"


def test_unstorable_state_is_refused_before_anything_is_written(tmp_path):
    class Opaque:
        pass

    with pytest.raises(CheckpointError, match=r"state\['algo'\]\['obj'\]: a .*Opaque cannot be stored"):
        save_checkpoint(tmp_path, 0, {"algo": {"obj": Opaque()}})
    with pytest.raises(CheckpointError, match=r"state\['names'\]: a numpy array of dtype <U1"):
        save_checkpoint(tmp_path, 0, {"names": np.array(["a", "b"])})
    with pytest.raises(CheckpointError, match="must be a str or int"):
        save_checkpoint(tmp_path, 0, {(1, 2): 3})
    assert list_checkpoints(tmp_path) == []


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"iteration": -1}, r"iteration: -1 is outside \[0, inf\)"),
        ({"iteration": 1.5}, "iteration: 1.5"),
        ({"keep": 0}, r"keep: 0 is outside \[1, inf\)"),
        ({"state": [1, 2]}, "state: list must be a dict"),
    ],
)
def test_bad_arguments_raise_value_error(tmp_path, kwargs, match):
    args = {"iteration": 0, "state": {}, "keep": 3, **kwargs}
    with pytest.raises(ValueError, match=match):
        save_checkpoint(tmp_path, args["iteration"], args["state"], keep=args["keep"])


# ------------------------------------------------------------------------------------------------
# missing, truncated, corrupted, foreign, newer
# ------------------------------------------------------------------------------------------------


def test_missing_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="checkpoint file does not exist"):
        load_checkpoint(tmp_path / "ckpt_000001.pt")
    with pytest.raises(CheckpointError, match=r"no checkpoint \(ckpt_\*.pt\)"):
        load_checkpoint(tmp_path)


def test_truncated_checkpoint_is_detected_by_the_sidecar(tmp_path):
    path = save_checkpoint(tmp_path, 3, {"w": torch.zeros(1000)})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"truncated or modified checkpoint \(\d+ bytes, the sidecar"):
        load_checkpoint(tmp_path)


def test_a_stale_sidecar_does_not_block_a_good_checkpoint(tmp_path):
    # a crash between writing the .pt and its sidecar (same iteration saved twice) leaves an old sidecar
    path = save_checkpoint(tmp_path, 4, {"w": torch.zeros(10)})
    sidecar = path.with_suffix(".json").read_text()
    save_checkpoint(tmp_path, 4, {"w": torch.zeros(5000)})
    path.with_suffix(".json").write_text(sidecar)
    assert load_checkpoint(tmp_path)["w"].shape == (5000,)


def test_truncated_checkpoint_without_sidecar_is_detected_by_torch(tmp_path):
    path = save_checkpoint(tmp_path, 3, {"w": torch.zeros(1000)})
    path.with_suffix(".json").unlink()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 200])
    with pytest.raises(CheckpointError, match="truncated, corrupted or not a torch file"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="truncated, corrupted or not a torch file"):
        checkpoint_info(path)  # the memory-mapped check sees it too


def test_corrupted_bytes_are_detected(tmp_path):
    path = tmp_path / "ckpt_000001.pt"
    path.write_bytes(os.urandom(4096))
    with pytest.raises(CheckpointError, match="cannot load checkpoint"):
        load_checkpoint(path)
    empty = tmp_path / "ckpt_000002.pt"
    empty.write_bytes(b"")
    with pytest.raises(CheckpointError, match="cannot load checkpoint"):
        load_checkpoint(empty)


def test_foreign_torch_file_without_marker(tmp_path):
    path = tmp_path / "model.pt"
    torch.save({"state_dict": {"w": torch.ones(2)}}, path)  # e.g. someone else's model file
    with pytest.raises(CheckpointError, match="foreign file, not a climb-rl checkpoint"):
        load_checkpoint(path)
    other = tmp_path / "list.pt"
    torch.save([1, 2, 3], other)
    with pytest.raises(CheckpointError, match="foreign file"):
        load_checkpoint(other)


class _Payload:
    """A class a malicious or foreign pickle could carry; weights_only must refuse to build it."""

    def __init__(self):
        self.x = 1


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_pickled_objects_are_refused_not_unpickled(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": ckpt.FORMAT_MARKER, "format_version": 1, "state": {"obj": _Payload()}}, path)
    with pytest.raises(CheckpointError, match="refusing to unpickle arbitrary code"):
        load_checkpoint(path)
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(CheckpointError, match="cannot load checkpoint"):
        load_checkpoint(plain)


def test_newer_format_version_is_refused(tmp_path):
    path = tmp_path / "future.pt"
    torch.save({"format": ckpt.FORMAT_MARKER, "format_version": ckpt.FORMAT_VERSION + 1, "iteration": 0,
                "created": "", "state": {}}, path)
    with pytest.raises(CheckpointError, match="is newer than this code's"):
        load_checkpoint(path)


def test_checkpoint_is_a_torch_zip_archive(tmp_path):
    # torch's zip format lets the loader see truncation (the central directory sits at the end)
    path = save_checkpoint(tmp_path, 0, {"w": torch.ones(3)})
    assert zipfile.is_zipfile(path)


def test_read_only_arrays_as_ray_hands_them_are_saved_without_a_warning(tmp_path):
    """Ray returns zero-copy read-only views; torch.from_numpy on them would warn (non-writable array)."""
    import warnings

    arrays = {"m": np.arange(6.0).reshape(2, 3), "zero_d": np.array(7, np.int64),
              "strided": np.arange(10.0, dtype=np.float32)[::2]}
    for a in arrays.values():
        a.setflags(write=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        path = save_checkpoint(tmp_path, 1, {"workers": [arrays], "learner": {"obs_norm": arrays["m"]}})
    back = load_checkpoint(path)["workers"][0]
    for k, a in arrays.items():
        assert back[k].dtype == a.dtype and back[k].shape == a.shape and np.array_equal(back[k], a)
        assert back[k].flags.writeable
