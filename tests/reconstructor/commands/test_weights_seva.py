"""`g4splat weights tiny|check --backend seva`: the tiny model passes the check; one renamed
tensor is named and the command exits non-zero."""

from __future__ import annotations

from safetensors.torch import load_file, save_file

from g4splat.cli import main


def test_weights_check_names_a_renamed_seva_tensor(tmp_path, capsys):
    assert main(["weights", "tiny", "--backend", "seva", "--out", str(tmp_path)]) == 0
    assert main(["weights", "check", "--backend", "seva", str(tmp_path)]) == 0
    assert "holds valid seva weights" in capsys.readouterr().out

    model = tmp_path / "seva" / "model.safetensors"
    state = load_file(model)
    state["middle_block.1.proj_in.weight_v2"] = state.pop("middle_block.1.proj_in.weight")
    save_file(state, model)
    code = main(["weights", "check", "--backend", "seva", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0
    assert f"{model}: missing tensor middle_block.1.proj_in.weight" in err
    assert f"{model}: unexpected tensor middle_block.1.proj_in.weight_v2" in err
