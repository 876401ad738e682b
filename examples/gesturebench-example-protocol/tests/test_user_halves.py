"""The example protocol's tests: the kit's contract check, then what is special here."""

from pathlib import Path

import pytest

import gesturebench
from gesturebench.cli import main
from gesturebench.interfaces import ProtocolOptions
from gesturebench.testing import check_plugin_is_lazy, check_protocol_contract
from gesturebench_example_protocol.options import UserHalvesOptions
from gesturebench_example_protocol.protocol import UserHalves

SUITE = Path(__file__).parents[1] / "suite.yaml"  # its dataset is swapped for the kit's


@pytest.fixture
def dataset(tiny_jigsaws_root: Path):
    """The kit's tiny JIGSAWS-layout dataset: users B, C, D; Suturing and Knot_Tying."""
    return gesturebench.create_dataset("jigsaws", root=str(tiny_jigsaws_root))


def test_protocol_keeps_the_contract(dataset) -> None:
    check_protocol_contract(UserHalves, dataset, options_model=UserHalvesOptions,
                            options=[{}, {"label_text": "index"}, {"tune_on": "none"}])


def test_listing_the_plugin_imports_nothing_heavy() -> None:
    assert check_plugin_is_lazy("gesturebench_example_protocol") == {
        "protocols": ["user-halves"]}


def test_halves_split_the_sorted_users(dataset) -> None:
    options = ProtocolOptions({}, UserHalvesOptions())
    plans = UserHalves().plan(dataset, tasks=["Suturing"], folds=None, tunes=True,
                              options=options)
    users = {v.id: v.user for v in dataset.videos()}
    assert [p.name for p in plans] == ["Suturing/first-half", "Suturing/second-half"]
    assert {users[v] for v in plans[0].fold.test} == {"B"}
    assert {users[v] for v in plans[0].fold.train} == {"C", "D"}
    assert plans[0].tuning is not None and plans[0].tuning.video_ids == plans[0].fold.train
    assert plans[0].tuning.label_text == "description"  # the model's default


def test_a_suite_selects_the_protocols_own_folds(tiny_jigsaws_root: Path, tmp_path: Path,
                                                capsys) -> None:
    suite = SUITE.read_text().replace(
        "{name: synthetic, root: auto, tasks: [Suturing], users: 4, trials: 1,\n"
        "          min_seconds: 15, max_seconds: 20}",
        f"{{name: jigsaws, root: {tiny_jigsaws_root}, tasks: [Suturing]}}")
    good, bad = tmp_path / "good.yaml", tmp_path / "bad.yaml"
    good.write_text(suite)
    bad.write_text(suite.replace("folds: [first-half]", "folds: [first-haf]"))
    assert main(["validate", str(good)]) == 0
    assert main(["run", str(good), "--dry-run"]) == 0  # planned: its fold, two grid cells
    assert "halves/clip-vit-b16/label_text=index/Suturing/first-half" in capsys.readouterr().out
    assert main(["validate", str(bad)]) == 2
    assert "unknown fold 'first-haf' (did you mean 'first-half'?)" in capsys.readouterr().err
