"""The example plugin's tests. The gesturebench test kit (``gesturebench.testing``, a pytest
plugin installed with gesturebench) checks the contract; the rest checks what is special here."""

import functools

import pytest
import torch

import gesturebench
from gesturebench.cli import main
from gesturebench.errors import GestureBenchError
from gesturebench.testing import check_encoder_contract, check_plugin_is_lazy
from gesturebench_example_encoder.encoder import ColourHistogramEncoder


def test_encoder_keeps_the_contract() -> None:
    # Given the class (a factory), the kit also builds it twice and compares the two.
    check_encoder_contract(ColourHistogramEncoder)
    check_encoder_contract(functools.partial(ColourHistogramEncoder, bins=4, grid=1))


def test_listing_the_plugin_imports_nothing_heavy() -> None:
    assert check_plugin_is_lazy("gesturebench_example_encoder") == {
        "encoders": ["colour-histogram"]}


def test_installed_plugin_is_found_by_name() -> None:
    encoder = gesturebench.create_encoder("colour-histogram", bins=4)
    assert encoder.spec.feature_dim == 3 * 4 * 2 * 2


def test_a_red_frame_fills_the_top_red_bin() -> None:
    encoder = ColourHistogramEncoder(bins=4, grid=1)
    red = torch.zeros(1, 3, 64, 64)
    red[:, 0] = 1.0
    features = encoder.encode(red)[0]  # [red bins 0..3, green bins 0..3, blue bins 0..3]
    assert features.tolist() == [0, 0, 0, 1, 1, 0, 0, 0, 1, 0, 0, 0]


def test_bad_options_are_one_line_errors() -> None:
    with pytest.raises(GestureBenchError, match="bins >= 2"):
        ColourHistogramEncoder(bins=1)


def test_a_typo_in_a_suite_fails_validate_before_any_work(tiny_suite, capsys) -> None:
    # The declared options model lets gesturebench check a suite without building anything.
    suite = tiny_suite({"name": "colour-histogram", "binz": 4})
    assert main(["validate", str(suite)]) == 2
    assert "unknown encoder 'colour-histogram' option 'binz' (did you mean 'bins'?)" in \
        capsys.readouterr().err


def test_runs_in_a_suite_next_to_a_built_in_encoder(tiny_suite, tmp_path) -> None:
    # tiny_suite (a kit fixture) writes a suite on a tiny generated dataset.
    suite = tiny_suite("colour-histogram", {"name": "clip-vit-b16", "weights": "random",
                                            "preset": "tiny"})
    run_dir, cache = tmp_path / "run", tmp_path / "cache"
    assert main(["run", str(suite), "--out", str(run_dir), "--cache", str(cache),
                 "--no-progress"]) == 0
    assert main(["report", str(run_dir), "--format", "csv", "--out",
                 str(tmp_path / "table.csv")]) == 0
    assert "colour-histogram" in (tmp_path / "table.csv").read_text()
