"""`benchmarks/scale.py --checkpoint/--resume`: a growth cut off and resumed is the
uninterrupted growth, bit for bit (a 10^5-cell growth takes hours and must survive a
cut-off).  The reference is the same script run through without a stop; the claim is
exact equality of every slot of the state, so nothing is compared to a tolerance."""

import json
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
import scale  # noqa: E402

CONFIG = os.path.join(os.path.dirname(__file__), "..", "..", "configs", "default.toml")


def _grow(tmp_path, name, target, resume=False):
    ck, js = str(tmp_path / f"{name}.npz"), str(tmp_path / f"{name}.json")
    scale.main(["--config", CONFIG, "--target", str(target), "--checkpoint", ck, "--json", js]
               + (["--resume"] if resume else []))
    with np.load(ck) as z:
        arrays = {k: z[k] for k in z.files if k != "_scale"}
    return arrays, json.load(open(js))


def test_a_resumed_growth_is_the_uninterrupted_one(tmp_path, capsys):
    whole, whole_rows = _grow(tmp_path, "whole", 12)
    part, part_rows = _grow(tmp_path, "cut", 6)
    assert len(part_rows["rows"]) < len(whole_rows["rows"])  # it did stop early
    resumed, rows = _grow(tmp_path, "cut", 12, resume=True)
    assert "resumed at t =" in capsys.readouterr().out
    assert set(resumed) == set(whole)
    for k in whole:
        np.testing.assert_array_equal(resumed[k], whole[k], err_msg=k)
    # the rows of both parts, in order, at the same simulated times
    assert [r["t_h"] for r in rows["rows"]] == [r["t_h"] for r in whole_rows["rows"]]
    assert [r["alive"] for r in rows["rows"]] == [r["alive"] for r in whole_rows["rows"]]
    assert rows["wall_s"] >= part_rows["wall_s"]  # the totals count the earlier part


def test_resume_without_a_checkpoint_is_one_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        scale.main(["--config", CONFIG, "--resume", "--checkpoint", str(tmp_path / "none.npz")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--resume needs an existing --checkpoint file" in err
