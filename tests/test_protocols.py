from __future__ import annotations

import pytest

from gesturebench import create_protocol
from gesturebench.errors import GestureBenchError
from tests.fakes import FakeDataset


def users_of(ds, ids):
    return {ds.video(v).user for v in ids}


@pytest.fixture(scope="module")
def ds():
    return FakeDataset()


def test_within_task_tunes_on_training_users_of_the_task(ds):
    plans = create_protocol("within-task").plan(ds, tasks=["Suturing"], folds=None, tunes=True,
                                                options={})
    assert [p.fold.name for p in plans] == ["B", "C", "D", "E"]
    for p in plans:
        tuning_users = users_of(ds, p.tuning.video_ids)
        assert p.fold.name not in tuning_users
        assert {ds.video(v).task for v in p.tuning.video_ids} == {"Suturing"}
        assert not set(p.tuning.video_ids) & set(p.fold.test)
        # with the defaults (target task, fold users) the tuning set is exactly the fold's
        # training videos: every one of them, and nothing of another task or user
        assert p.tuning.video_ids == tuple(sorted(p.fold.train))
        assert p.tuning.held_out == p.fold.test


def test_paper_tuning_users_reproduces_the_leak_on_request(ds):
    plans = create_protocol("within-task").plan(ds, tasks=["Suturing"], folds=["B"], tunes=True,
                                                options={"tuning_users": "paper",
                                                         "tuning_tasks": "all"})
    (p,) = plans
    # the paper's code kept the test user's other-task videos
    assert "B" in users_of(ds, p.tuning.video_ids)
    assert not set(p.tuning.video_ids) & set(p.fold.test)
    # on the target task alone, the leak has nothing to leak
    (q,) = create_protocol("within-task").plan(ds, tasks=["Suturing"], folds=["B"], tunes=True,
                                               options={"tuning_users": "paper"})
    assert "B" not in users_of(ds, q.tuning.video_ids)


def test_untunable_encoder_gets_no_tuning(ds):
    plans = create_protocol("within-task").plan(ds, tasks=["Knot_Tying"], folds=["C"],
                                                tunes=False, options={})
    assert plans[0].tuning is None


def test_zero_shot_records_unseen_gestures(ds):
    proto = create_protocol("zero-shot")
    (p,) = proto.plan(ds, tasks=["Suturing"], folds=["B"], tunes=True,
                      options={"gestures": "G1-G5", "label_text": "index"})
    assert p.tuning.gestures == ("G1", "G2", "G3", "G4", "G5")
    assert p.tuning.label_text == "index"
    assert p.unseen == ("G6", "G8", "G9", "G10", "G11")
    (kt,) = proto.plan(ds, tasks=["Knot_Tying"], folds=["B"], tunes=True,
                       options={"gestures": ["G1", "G2", "G3", "G4", "G5", "G6", "G7", "G8", "G9",
                                             "G10"]})
    assert kt.tuning.gestures == ("G1",)
    assert kt.unseen == ("G11", "G12", "G13", "G14", "G15")


@pytest.mark.parametrize("gestures", ["G1-G50", "G0-G3", ["G1", "G16"], "G99"])
def test_zero_shot_refuses_gestures_outside_the_label_space(ds, gestures):
    """G1-G50 for G1-G5 would tune on every gesture; a gap inside the numbering (G7, absent
    from this tree) is spanned by ranges without complaint (test above)."""
    with pytest.raises(GestureBenchError, match=r"outside this dataset's gestures: G1, G2"):
        create_protocol("zero-shot").plan(ds, tasks=["Suturing"], folds=["B"], tunes=True,
                                          options={"gestures": gestures})


def test_zero_shot_none_means_untuned_and_all_unseen(ds):
    (p,) = create_protocol("zero-shot").plan(ds, tasks=["Knot_Tying"], folds=["B"], tunes=True,
                                             options={"gestures": "none"})
    assert p.tuning is None
    assert p.unseen == tuple(ds.vocabulary("Knot_Tying").ids)


def test_zero_shot_all_is_reported_as_all_seen(ds):
    (p,) = create_protocol("zero-shot").plan(ds, tasks=["Suturing"], folds=["B"], tunes=True,
                                             options={"gestures": "all"})
    assert p.tuning.gestures is None and p.unseen == ()
    full = ["G1", "G2", "G3", "G4", "G5", "G6", "G8", "G9", "G10", "G11"]
    (q,) = create_protocol("zero-shot").plan(ds, tasks=["Suturing"], folds=["B"], tunes=True,
                                             options={"gestures": full})
    assert q.unseen == ()


def test_zero_shot_requires_gestures(ds):
    with pytest.raises(GestureBenchError, match="gestures"):
        create_protocol("zero-shot").plan(ds, tasks=["Suturing"], folds=None, tunes=True,
                                          options={})


def test_cross_task_tunes_on_the_other_task_with_fold_users(ds):
    plans = create_protocol("cross-task").plan(ds, tasks=["Suturing", "Knot_Tying"],
                                               folds=["D"], tunes=True, options={})
    by_task = {p.task: p for p in plans}
    su, kt = by_task["Suturing"], by_task["Knot_Tying"]
    assert {ds.video(v).task for v in su.tuning.video_ids} == {"Knot_Tying"}
    assert {ds.video(v).task for v in kt.tuning.video_ids} == {"Suturing"}
    for p in plans:
        assert "D" not in users_of(ds, p.tuning.video_ids)
        assert users_of(ds, p.tuning.video_ids) == users_of(ds, p.fold.train)
    assert su.axes["source_task"] == "Knot_Tying"


def test_cross_task_rejects_same_task(ds):
    with pytest.raises(GestureBenchError, match="equals"):
        create_protocol("cross-task").plan(ds, tasks=["Suturing"], folds=None, tunes=True,
                                           options={"source_task": "Suturing"})


def test_keep_labels_needs_a_dataset_that_defines_it(ds):
    """The fake dataset has no label numbering: a one-line error, never a traceback."""
    with pytest.raises(GestureBenchError, match="does not define keep_labels"):
        create_protocol("zero-shot").plan(ds, tasks=["Suturing"], folds=None, tunes=True,
                                          options={"keep_labels": 6})
    with pytest.raises(GestureBenchError, match="not both"):
        create_protocol("zero-shot").plan(ds, tasks=["Suturing"], folds=None, tunes=True,
                                          options={"keep_labels": 6, "gestures": "G1-G5"})


def test_axis_text_writes_gesture_lists_back_as_ranges():
    proto = create_protocol("zero-shot")
    assert proto.axis_text("gestures", ["G1", "G2", "G3"]) == "G1-G3"
    assert proto.axis_text("gestures", ["G3", "G7"]) == "G3+G7"
    assert proto.axis_text("gestures", None) == "none"
    assert proto.axis_text("keep_labels", 6) == "6"
