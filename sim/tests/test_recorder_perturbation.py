"""Recorder perturbations for robustness tests: depth noise and half-occluded objects."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from fmimic_sim.__main__ import main
from fmimic_sim.recorder import Options, add_depth_noise, half_occlude, record

W, H, FPS = 96, 72, 5.0


def test_half_occlude_covers_half_of_the_mask_in_front_of_it():
    rng = np.random.default_rng(3)
    depth = np.full((40, 60), 0.8, dtype=np.float32)
    mask = np.zeros((40, 60), dtype=np.uint16)
    mask[10:30, 15:45] = 4  # 600 pixels of object 4
    mask[0:5, 0:5] = 2
    before_depth, before_mask = depth.copy(), mask.copy()
    covered = half_occlude(depth, mask, 4, rng)
    assert covered == 300
    assert (mask == 4).sum() == 300
    hidden = (before_mask == 4) & (mask == 0)
    assert hidden.sum() == 300
    # The occluder stands 5 cm in front; nothing else changes.
    assert np.allclose(depth[hidden], 0.75)
    assert np.array_equal(depth[~hidden], before_depth[~hidden])
    assert (mask == 2).sum() == 25
    # The covered pixels lie on one side of a line: the two halves' centroids are apart.
    v, u = np.nonzero(hidden)
    kv, ku = np.nonzero(mask == 4)
    assert np.hypot(u.mean() - ku.mean(), v.mean() - kv.mean()) > 5.0
    assert half_occlude(depth, mask, 9, rng) == 0


def test_depth_noise_has_the_requested_spread_on_valid_pixels_only():
    rng = np.random.default_rng(5)
    depth = np.full((200, 200), 0.7, dtype=np.float32)
    depth[:20] = 0.0
    add_depth_noise(depth, 0.005, rng)
    assert np.all(depth[:20] == 0.0)
    noise = depth[20:] - 0.7
    assert abs(noise.mean()) < 3e-4
    assert abs(noise.std() - 0.005) < 3e-4


def _frames(path):
    """Per frame: (depth mm uint16, mask), and the metadata."""
    depth, mask = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/camera/depth", "/camera/mask"]):
            img = np.frombuffer(msg.data, dtype="<u2").reshape(msg.height, msg.width)
            (depth if channel.topic == "/camera/depth" else mask).append(img.astype(np.int64))
    return depth, mask, meta["fmimic"]


@pytest.fixture(scope="module")
def clean_and_perturbed(tmp_path_factory):
    d = tmp_path_factory.mktemp("perturb")
    clean, noisy = d / "clean.mcap", d / "noisy.mcap"
    record("stack_block", "seen", 1, str(clean), Options(width=W, height=H, fps=FPS))
    result = record("stack_block", "seen", 1, str(noisy),
                    Options(width=W, height=H, fps=FPS, depth_noise_mm=5.0, occlude=0.2))
    return _frames(clean), _frames(noisy), result


def test_a_perturbed_recording_is_the_clean_one_with_noise_and_occluders(clean_and_perturbed):
    (d0, m0, meta0), (d1, m1, meta1), result = clean_and_perturbed
    assert len(d0) == len(d1) and len(d0) > 20
    p = json.loads(meta1["perturbation"])
    assert p["depth_noise_mm"] == 5.0 and p["occlude"] == 0.2
    occluded = set(p["occluded_frames"])
    assert result["occluded_frames"] == len(occluded)
    # About a fifth of the frames (binomial: 5–45 % with overwhelming probability).
    assert 0.05 * len(d0) <= len(occluded) <= 0.45 * len(d0), sorted(occluded)
    labels = {v: int(k) for k, v in json.loads(meta1["mask_labels"]).items()}
    noise = []
    for i in range(len(d0)):
        if i in occluded:
            # Every object but the table loses about half its pixels; the table none.
            for name in ("block", "base_block"):
                n0, n1 = (m0[i] == labels[name]).sum(), (m1[i] == labels[name]).sum()
                if n0 >= 20:
                    assert abs(n1 - n0 / 2) <= 1 + 0.05 * n0, (i, name, n0, n1)
            assert (m1[i] == labels["table"]).sum() == (m0[i] == labels["table"]).sum()
        else:
            assert np.array_equal(m0[i], m1[i]), i
            valid = d0[i] > 0
            noise.append((d1[i] - d0[i])[valid])
    noise = np.concatenate(noise)
    # 5 mm Gaussian, quantised to whole millimetres.
    assert abs(noise.mean()) < 0.2 and abs(noise.std() - 5.0) < 0.3, (noise.mean(), noise.std())


def test_perturbations_are_seeded(tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    opts = dict(width=32, height=24, fps=4.0, depth_noise_mm=2.0, occlude=0.5)
    record("reach_target", "seen", 0, str(a), Options(**opts))
    record("reach_target", "seen", 0, str(b), Options(**opts))
    (da, ma, meta_a), (db, mb, meta_b) = _frames(a), _frames(b)
    assert json.loads(meta_a["perturbation"]) == json.loads(meta_b["perturbation"])
    assert all(np.array_equal(x, y) for x, y in zip(da, db))
    c = tmp_path / "c.mcap"
    record("reach_target", "seen", 0, str(c), Options(**opts, perturb_seed=9))
    dc, _, _ = _frames(c)
    assert not all(np.array_equal(x, y) for x, y in zip(da, dc))


def test_bad_perturbation_options_are_rejected(tmp_path, capsys):
    out = str(tmp_path / "x.mcap")
    assert main(["record", "--task", "reach_target", "--depth-noise-mm", "-1", "--out", out]) == 1
    assert "depth noise" in capsys.readouterr().err
    assert main(["record", "--task", "reach_target", "--occlude", "1.5", "--out", out]) == 1
    assert "occluded fraction" in capsys.readouterr().err
    assert main(["record", "--task", "reach_target", "--width", "32", "--height", "24", "--occlude", "0.5",
                 "--occlude-objects", "nothing", "--out", out]) == 1
    assert "no object nothing" in capsys.readouterr().err
