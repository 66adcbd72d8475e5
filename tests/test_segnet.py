"""The segmentation U-Net (SPEC §2 stage 1b) on a handful of tiny renders."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from modrob_drake.perception import dataset as ds
from modrob_drake.perception import segnet as sn


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    out = tmp_path_factory.mktemp("seg") / "set"
    # categories 0..11 cover every surface kind; 12 tiny frames
    ds.make_dataset(out, surfaces=12, seed=21, resolution=(96, 64), progress=False)
    return out


def test_segnet_trains_and_beats_all_background(renders, tmp_path):
    torch.set_num_threads(2)
    out = tmp_path / "seg.pt"
    net = sn.train_segnet(renders, out, epochs=60, seed=0, progress=False, batch_size=8,
                          input_size=(96, 64),
                          lr=5e-3, val_every=4)
    meta = net.meta
    assert meta["n_train"] == 9 and meta["n_heldout"] == 3
    assert meta["losses"][-1] < 0.6 * meta["losses"][0]
    held = meta["heldout_iou"]["mean"]
    print("held-out IoU", meta["heldout_iou"], "loss", meta["losses"][0], meta["losses"][-1])
    assert held > meta["background_iou"] + 0.3           # all-background scores 0
    # the file loads with weights_only=True and gives the same masks
    blob = torch.load(out, weights_only=True)
    assert blob["meta"]["format"] == sn.FORMAT
    again = sn.load_segnet(out)
    s = ds.load_sample(ds.list_samples(renders)[3])
    m1 = sn.segment(net, s["rgb"], s["depth_noisy"])
    m2 = sn.segment(again, s["rgb"], s["depth_noisy"])
    assert m1.dtype == bool and m1.shape == s["label"].shape and np.array_equal(m1, m2)
    # the evaluation runs the classifier through the net's masks
    res = ds.evaluate_dataset(renders, mask="net", segnet=out)
    assert res["n_surfaces"] == 12 and 0.0 <= res["segnet_iou"]["mean"] <= 1.0


def test_segnet_is_seeded_and_validates(renders, tmp_path):
    a = sn.train_segnet(renders, None, epochs=2, seed=5, progress=False, batch_size=4,
                        input_size=(64, 48))
    b = sn.train_segnet(renders, None, epochs=2, seed=5, progress=False, batch_size=4,
                        input_size=(64, 48))
    assert a.meta["losses"] == b.meta["losses"]
    with pytest.raises(ValueError):
        sn.train_segnet(renders, None, epochs=0)
    with pytest.raises(ValueError):
        sn.load_segnet(tmp_path / "missing.pt")
    with pytest.raises(ValueError):
        sn.segment("not a net", np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8), np.float32))
    with pytest.raises(ValueError):
        sn.prepare_input(np.zeros((8, 8, 3), np.uint8), np.zeros((9, 8), np.float32))
