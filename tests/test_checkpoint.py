"""VGN checkpoints: the round trip, metadata, the input mapping they carry, and bad files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping import checkpoint as ckpt
from nbv_mj.grasping import detection
from nbv_mj.grasping.detection import VGN
from nbv_mj.grasping.network import ARCHITECTURE, VGNNet

G = 40


def test_a_checkpoint_carries_its_input_mapping(tmp_path, monkeypatch):
    path = ckpt.save_checkpoint(tmp_path / "band.pt", VGNNet("narrow_band"))
    untrained_net, _ = ckpt.load_checkpoint(path)
    assert untrained_net.input_mapping == "narrow_band"
    assert ckpt.load_checkpoint(ckpt.save_checkpoint(tmp_path / "obs.pt", VGNNet()))[0].input_mapping == "observed"
    assert ckpt.load_checkpoint()[0].input_mapping == "observed"  # the shipped weights predate the option
    seen = []
    real = detection.tsdf_to_network_input
    monkeypatch.setattr(detection, "tsdf_to_network_input",
                        lambda v, w, mapping="observed": seen.append(mapping) or real(v, w, mapping))
    values = np.zeros((G, G, G), np.float32)
    weights = np.ones_like(values)
    VGN(path).predict(values, weights)
    assert seen == ["narrow_band"]  # detection feeds the input the network was trained on
    with pytest.raises(InputError, match="input mapping"):
        VGNNet("raw")


def test_checkpoint_round_trip(untrained_net, tmp_path):
    path = ckpt.save_checkpoint(tmp_path / "sub" / "vgn.pt", untrained_net, {"epochs": 3, "note": "test"})
    loaded, meta = ckpt.load_checkpoint(path)
    assert meta == {"epochs": 3, "note": "test"}
    x = torch.rand(1, 1, G, G, G)
    with torch.no_grad():
        for a, b in zip(untrained_net(x), loaded(x)):
            torch.testing.assert_close(a, b, atol=0, rtol=0)
    vgn = VGN(path)
    assert vgn.metadata["epochs"] == 3


def test_checkpoint_metadata_must_be_json(untrained_net, tmp_path):
    with pytest.raises(InputError, match="JSON"):
        ckpt.save_checkpoint(tmp_path / "x.pt", untrained_net, {"bad": object()})


def test_checkpoint_errors(untrained_net, tmp_path):
    good = ckpt.save_checkpoint(tmp_path / "good.pt", untrained_net)
    data = good.read_bytes()

    missing = tmp_path / "missing.pt"
    with pytest.raises(InputError, match="does not exist.*nbv-mj train") as e:
        ckpt.load_checkpoint(missing)
    assert str(missing) in str(e.value)

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="corrupt or truncated") as e:
        ckpt.load_checkpoint(truncated)
    assert str(truncated) in str(e.value)

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(InputError, match="corrupt or truncated"):
        ckpt.load_checkpoint(garbage)

    foreign = tmp_path / "foreign.pt"
    torch.save({"model": untrained_net.state_dict()}, foreign)
    with pytest.raises(InputError, match="not an nbv_mj VGN checkpoint"):
        ckpt.load_checkpoint(foreign)

    def variant(name: str, **changes) -> str:
        payload = torch.load(good, weights_only=True)
        payload.update(changes)
        torch.save(payload, tmp_path / name)
        return tmp_path / name

    with pytest.raises(InputError, match="version"):
        ckpt.load_checkpoint(variant("v3.pt", version=3))
    other_arch = dict(ARCHITECTURE, encoder=[[1, 8, 5], [8, 32, 3], [32, 64, 3]])
    with pytest.raises(InputError, match=r"another architecture.*encoder"):
        ckpt.load_checkpoint(variant("arch.pt", architecture=other_arch))
    state = {k: v for k, v in untrained_net.state_dict().items() if not k.startswith("heads.width")}
    with pytest.raises(InputError, match="do not fit"):
        ckpt.load_checkpoint(variant("state.pt", state_dict=state))
    with pytest.raises(InputError, match="directory"):
        ckpt.load_checkpoint(tmp_path)


def test_default_checkpoint_missing_says_how_to_get_it(monkeypatch, tmp_path):
    monkeypatch.setattr(ckpt, "default_checkpoint_path", lambda: tmp_path / "weights" / "vgn.pt")
    with pytest.raises(InputError, match="nbv-mj train"):
        VGN()
    assert ckpt.default_checkpoint_path().name == "vgn.pt"
