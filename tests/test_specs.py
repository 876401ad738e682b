"""The planner → worker contract (:mod:`gesturebench.stages.specs`): every stage of a plan
survives JSON (how it reaches a ``torchrun`` rank) and pickling (a Slurm job) unchanged, and
its id is the key of its spec's key inputs, computed again from the record alone."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import pytest

from gesturebench.keys import stage_key
from gesturebench.runner import plan_suite
from gesturebench.stages.specs import (
    CombineSpec,
    DatasetRef,
    ExtractSpec,
    FitSpec,
    ScoreSpec,
    Stage,
    TuneSpec,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def kinematics_plan(tmp_path_factory: pytest.TempPathFactory):
    """The kinematics suite, planned from the catalogue (no data, no weights): tune, extract,
    combine, fit and score stages."""
    tmp = tmp_path_factory.mktemp("specs")
    suite = tmp / "kinematics.yaml"
    shutil.copy(ROOT / "suites" / "kinematics.yaml", suite)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GESTUREBENCH_CACHE", str(tmp / "cache"))
        mp.setenv("GESTUREBENCH_WEIGHTS", str(tmp / "no-weights"))
        for var in ("JIGSAWS_ROOT", "RARP45_ROOT", "SARRARP50_ROOT"):
            mp.setenv(var, str(tmp / "no-data"))
        return plan_suite(suite, dry_run=True, device="cpu")[1]


def test_every_stage_round_trips_and_keys_from_its_spec(kinematics_plan) -> None:
    kinds = {type(s.spec) for s in kinematics_plan.stages.values()}
    assert {TuneSpec, ExtractSpec, CombineSpec, FitSpec, ScoreSpec} <= kinds
    for stage in kinematics_plan.stages.values():
        again = Stage.model_validate_json(stage.model_dump_json())
        assert type(again.spec) is type(stage.spec)
        assert again.model_dump(mode="json") == stage.model_dump(mode="json")
        assert pickle.loads(pickle.dumps(stage)) == stage
        assert again.id == stage_key(again.kind, again.spec.key_inputs())
        assert stage.gpu is not isinstance(stage.spec, (CombineSpec, ScoreSpec))


def test_a_spec_is_frozen(kinematics_plan) -> None:
    stage = next(iter(kinematics_plan.stages.values()))
    with pytest.raises(ValueError, match="frozen"):
        stage.spec.dataset = DatasetRef(name="other")  # type: ignore[misc]


def test_a_cell_names_its_stages(kinematics_plan) -> None:
    for cell in kinematics_plan.cells:
        ids = cell.upstream.ids()
        assert ids["score"] == cell.score
        assert set(kinematics_plan.stages[cell.score].deps) == {ids["fit"], ids["extract"]}
        fit = kinematics_plan.stages[ids["fit"]].spec
        assert isinstance(fit, FitSpec) and fit.train == cell.fold_plan.fold.train


def test_dataset_options_are_assembled_once() -> None:
    ref = DatasetRef(name="d", root="/r", tasks=("A",), options={"seed": 1})
    assert ref.plugin_options() == {"seed": 1, "tasks": ["A"]}
    assert DatasetRef(name="d").plugin_options() == {}
    assert ref.entry() == {"name": "d", "root": "/r", "tasks": ["A"], "seed": 1}
