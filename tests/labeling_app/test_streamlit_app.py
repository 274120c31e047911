"""AppTest runs of the whole labelling page against a real dataset (Parquet + PNG + SQLite label store)."""

from __future__ import annotations

import re
import sys

import pyarrow as pa
import pytest
from streamlit import config as st_config
from streamlit.testing.v1 import AppTest

from labeling_app.text import esc
from pipeline.curation.sets import read_queue
from pipeline.dataset.images import write_png
from pipeline.dataset.manifest import read_frames, write_frames_part
from pipeline.labels.agreement import cohen_kappa
from tests.factories import FactoryDataset, make_dataset
from tests.labeling_app.conftest import APP, TIMEOUT_S, AppFactory, store_of


def page_source(at: AppTest) -> str:
    """The Markdown sources of the page's texts (what Streamlit renders)."""
    parts = [m.value for m in at.markdown]
    for kind in (at.caption, at.error, at.warning, at.info, at.success):
        parts += [str(e.value) for e in kind]
    return "\n".join(parts)


def page_text(at: AppTest) -> str:
    """The page's texts with Markdown's backslash escapes resolved and word joiners dropped (as they read)."""
    return re.sub(r"\\([!-/:-@\[-`{-~])", r"\1", page_source(at)).replace("\u2060", "")


def args(ds: FactoryDataset, annotator: str = "ann", *extra: str) -> list[str]:
    """The app's arguments; AppTest clicks come faster than a person looks, so the double-press guard is off."""
    return ["--dataset", str(ds.layout.root), "--annotator", annotator, "--min-view-ms", "0", *extra]


def candidates(ds: FactoryDataset, split: str = "train") -> list[str]:
    return read_queue(ds.layout, split, "candidates")


def press(at: AppTest, key: str) -> AppTest:
    at.button(key=key).click().run()
    assert not at.exception, at.exception
    return at


def test_page_shows_first_frame_with_context(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    assert not at.exception
    text = page_text(at)
    first = candidates(dataset)[0]
    assert "frame **1** of 9" in text
    assert "**building** `alpha`" in text and "rec0.bag" in text and "**time** 2023-" in text
    assert "v_th = 0.3 m/s" in text and "[i - 5, i + 3]" in text
    bars = [p.proto.text for p in at.get("progress")]
    assert bars == ["train: NO GO found 0 / 3", "train: positives 5 / 5"]
    # the main image is the 128 px frame shown 4x with nearest-neighbour, between its two neighbours
    captions = [c for img in at.image for c in img.captions]
    assert captions == [f"{esc(first)} (128 px shown 4x, nearest neighbour)", "previous sampled frame",
                        "next sampled frame", "speed around sample 22 of rec0\\.bag"]
    assert all(img.proto.imgs[0].url for img in at.image)
    labels = {b.proto.label: b.proto.shortcut for b in at.button}
    assert labels["GO"].lower() == "g" and labels["NO GO"].lower() == "n" and labels["Unsure"].lower() == "u"
    assert labels["Undo"].lower() == "z" and labels["Previous"].lower() == "left"
    assert labels["Next"].lower() == "right"


@pytest.mark.parametrize(("key", "label"), [("lbl_go", "go"), ("lbl_no_go", "no_go"), ("lbl_unsure", "unsure")])
def test_page_label_button_commits_and_advances(dataset: FactoryDataset, app: AppFactory, key: str,
                                                label: str) -> None:
    at = app(*args(dataset))
    press(at, key)
    events = store_of(dataset).events()
    assert [(e.frame_id, e.label, e.annotator, e.source, e.queue) for e in events] == \
        [(candidates(dataset)[0], label, "ann", "app", "train/candidates")]
    assert "frame **2** of 9" in page_text(at)
    assert at.session_state["positions"]["train/candidates"] == 1


def test_page_undo_retracts_and_shows_frame_again(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    press(at, "lbl_go")
    press(at, "lbl_no_go")
    assert "frame **3** of 9" in page_text(at)
    press(at, "lbl_undo")
    q = candidates(dataset)
    store = store_of(dataset)
    assert [e.label for e in store.events()] == ["go", "no_go", "retract"]
    assert store.events()[-1].frame_id == q[1]
    assert set(store.current_for("ann")) == {q[0]}
    text = page_text(at)
    assert "frame **2** of 9 · not labelled by you yet" in text and "Undid NO GO" in text
    press(at, "lbl_unsure")  # label it again: the page moves on to the first frame not labelled
    assert store.current_for("ann")[q[1]].label == "unsure"
    assert "frame **3** of 9" in page_text(at)


def test_page_ignores_a_label_key_pressed_before_the_frame_could_be_seen(dataset: FactoryDataset,
                                                                          app: AppFactory) -> None:
    at = app("--dataset", str(dataset.layout.root), "--annotator", "ann", "--min-view-ms", "60000")
    press(at, "lbl_go")
    assert store_of(dataset).events() == []
    text = page_text(at)
    assert "Ignored a key pressed" in text and "frame **1** of 9" in text


def test_page_left_right_navigate_without_labelling(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    press(at, "lbl_next")
    press(at, "lbl_next")
    assert "frame **3** of 9" in page_text(at)
    press(at, "lbl_prev")
    assert "frame **2** of 9" in page_text(at)
    assert store_of(dataset).events() == []
    assert at.button(key="lbl_prev").disabled is False
    press(at, "lbl_prev")
    assert at.button(key="lbl_prev").disabled is True


def test_page_resumes_at_first_unlabelled_after_restart(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    press(at, "lbl_go")      # frame 1
    press(at, "lbl_next")    # skip frame 2
    press(at, "lbl_no_go")   # frame 3
    press(at, "lbl_go")      # frame 4
    restarted = app(*args(dataset))  # a new session: nothing carried over but the label store
    text = page_text(restarted)
    assert "frame **2** of 9 · not labelled by you yet" in text and "labelled 3 of 9" in text
    other = app(*args(dataset, "bea"))  # resume is per annotator
    assert "frame **1** of 9" in page_text(other)


def test_page_extends_an_exhausted_candidate_queue(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    for _ in range(9):
        press(at, "lbl_go")  # no NO GO found among the 9 candidates: the target (3) is not met
    assert "You have labelled every frame of this queue (9)" in page_text(at)
    assert at.button(key="lbl_go").disabled
    press(at, "extend")
    assert len(candidates(dataset)) == 96  # every unlabelled train frame (fewer than the 200 asked for)
    text = page_text(at)
    assert "Added 87 candidates." in text and "frame **10** of 96" in text
    press(at, "lbl_no_go")
    assert store_of(dataset).events()[-1].frame_id == candidates(dataset)[9]


def test_page_positive_review_replaces_rejected(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset, "ann", "--queue", "positives"))
    assert "Review auto-positives · train" in page_text(at) and "of 5" in page_text(at)
    press(at, "lbl_no_go")  # reject the first auto-positive: the next of the seeded order joins the queue
    assert "of 6" in page_text(at)
    ev = store_of(dataset).events()[-1]
    assert ev.queue == "train/positives" and ev.frame_id == read_queue(dataset.layout, "train", "positives")[0]


def test_page_test_split_queue(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    at.sidebar.radio(key="split").set_value("test").run()
    press(at, "lbl_no_go")
    ev = store_of(dataset).events()[-1]
    assert ev.queue == "test/candidates" and ev.frame_id == candidates(dataset, "test")[0]
    assert "gamma" in page_text(at)


def test_page_val_split_queue(val_dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(val_dataset))
    radio = at.sidebar.radio(key="split")
    assert list(radio.options) == ["train", "val", "test"]
    assert "validation buildings: gamma" in page_text(at) and "calibration parts are in no queue" in page_text(at)
    radio.set_value("val").run()
    press(at, "lbl_no_go")
    ev = store_of(val_dataset).events()[-1]
    assert ev.queue == "val/candidates" and ev.frame_id == candidates(val_dataset, "val")[0]
    assert "**building** `gamma`" in page_text(at)
    assert [p.proto.text for p in at.get("progress")] == ["val: NO GO found 1 / 3", "val: positives 5 / 5"]
    at.sidebar.radio(key="view").set_value("Status").run()
    assert not at.exception
    assert "**val**: Cohen's κ" in page_text(at)


def test_page_starts_in_val_with_the_option(val_dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(val_dataset, "ann", "--split", "val", "--queue", "positives"))
    assert "Review auto-positives · val" in page_text(at)
    press(at, "lbl_go")
    assert store_of(val_dataset).events()[-1].queue == "val/positives"


def test_page_val_option_without_val_buildings_shows_train(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset, "ann", "--split", "val"))
    assert not at.exception
    assert "has no `val` split: showing train" in page_text(at)
    assert list(at.sidebar.radio(key="split").options) == ["train", "test"]
    assert "Negative candidates · train" in page_text(at)


def test_page_review_filters_and_changes_a_label(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    for key in ("lbl_go", "lbl_no_go", "lbl_go"):
        press(at, key)
    at.sidebar.radio(key="view").set_value("Review").run()
    assert "Review · 3 labels match" in page_text(at)
    at.multiselect(key="f_label").set_value(["no_go"]).run()
    text = page_text(at)
    q = candidates(dataset)
    assert "Review · 1 labels match" in text and "**NO GO** by ann" in text
    press(at, "rev_go")
    store = store_of(dataset)
    assert store.current_for("ann")[q[1]].label == "go"
    assert store.events()[-1].queue == "train/review"
    assert "No labels match these filters." in page_text(at)
    at.multiselect(key="f_label").set_value(["go"]).run()
    assert "Review · 3 labels match" in page_text(at)


def test_page_review_only_disagreements(dataset: FactoryDataset, app: AppFactory) -> None:
    q = candidates(dataset)
    store = store_of(dataset)
    store.add_many([(q[0], "go"), (q[1], "no_go"), (q[2], "no_go")], "ann", source="app")
    store.add_many([(q[0], "go"), (q[1], "go"), (q[2], "no_go")], "bea", source="app")
    at = app(*args(dataset))
    at.sidebar.radio(key="view").set_value("Review").run()
    assert "Review · 6 labels match" in page_text(at)
    at.checkbox(key="f_disagree").check().run()
    assert "Review · 2 labels match" in page_text(at)
    table = at.dataframe[0].value
    assert set(table["frame_id"]) == {q[1]} and sorted(table["annotator"]) == ["ann", "bea"]
    press(at, "rev_go")  # ann now agrees with bea: no disagreement left
    assert "No labels match these filters." in page_text(at)


def test_page_two_annotators_and_kappa(dataset: FactoryDataset, app: AppFactory) -> None:
    a = app(*args(dataset, "ann"))
    b = app(*args(dataset, "bea", "--queue", "overlap"))  # two sessions open at once
    for key in ("lbl_go", "lbl_no_go", "lbl_no_go", "lbl_go"):
        press(a, key)
    b = app(*args(dataset, "bea", "--queue", "overlap"))
    assert "Double annotation · train" in page_text(b) and "of 4" in page_text(b)
    for key in ("lbl_go", "lbl_no_go", "lbl_go", "lbl_unsure"):
        press(b, key)
        press(a, "lbl_no_go")  # interleaved writes from the other session
    store = store_of(dataset)
    assert len(store.events()) == 12 and store.annotators() == ["ann", "bea"]
    ann, bea = store.current_for("ann"), store.current_for("bea")
    common = sorted(set(ann) & set(bea))
    assert len(common) == 4
    expected = cohen_kappa([ann[f].label for f in common], [bea[f].label for f in common])
    assert expected is not None
    b.sidebar.radio(key="view").set_value("Status").run()
    assert not b.exception
    text = page_text(b)
    assert f"**train**: Cohen's κ between the primary annotator and the others: {expected:.3f} (ann vs bea on 4 " \
        "frames)" in text
    assert f"κ **{expected:.2f} (ann vs bea, 4 frames)**" in text  # the progress strip
    table = b.dataframe[1].value
    row = table[table["split"] == "train"].iloc[0]
    assert row["frames both labelled"] == 4 and row["Cohen's κ"] == round(expected, 3)
    differ = sorted(f for f in common if ann[f].label != bea[f].label)
    assert differ and b.expander[0].label.startswith(f"{len(differ)} disagreement(s)")
    assert sorted(b.dataframe[2].value["frame_id"]) == differ


def test_page_two_tabs_of_one_annotator_lose_nothing(dataset: FactoryDataset, app: AppFactory) -> None:
    tab1, tab2 = app(*args(dataset)), app(*args(dataset))
    for key in ("lbl_go", "lbl_no_go", "lbl_unsure"):
        press(tab1, key)
        press(tab2, key)
    events = store_of(dataset).events()
    assert len(events) == 6 and all(e.annotator == "ann" for e in events)
    q = candidates(dataset)
    # both tabs showed the same frames in step: every press is an event, the latest one is the current label
    assert [e.frame_id for e in events] == [q[0], q[0], q[1], q[1], q[2], q[2]]
    assert {f: e.label for f, e in store_of(dataset).current_for("ann").items()} == \
        {q[0]: "go", q[1]: "no_go", q[2]: "unsure"}
    tab3 = app(*args(dataset))  # a tab opened now resumes after both
    assert "frame **4** of 9" in page_text(tab3)


def test_page_escaping_image_path_is_refused(dataset: FactoryDataset, app: AppFactory) -> None:
    layout = dataset.layout
    first = candidates(dataset)[0]
    rec = first.split(":")[0]
    outside = layout.root.parent / "outside.png"
    write_png(outside, pa.array([0]).to_numpy().reshape(1, 1, 1).repeat(3, axis=2).astype("uint8"))
    part = read_frames(layout).filter(pa.compute.equal(read_frames(layout)["recording_id"], rec))
    paths = [("../outside.png" if f.startswith(first) else p)
             for f, p in zip(part["frame_id"].to_pylist(), part["image_path"].to_pylist(), strict=True)]
    write_frames_part(layout, rec, part.set_column(part.schema.get_field_index("image_path"), "image_path",
                                                   pa.array(paths, pa.string())))
    at = app(*args(dataset))
    assert not at.exception
    text = page_text(at)
    assert "Cannot show this frame." in text and "../outside.png: path escapes the dataset directory" in text
    assert at.button(key="lbl_go").disabled and at.button(key="lbl_no_go").disabled
    press(at, "lbl_next")  # the person can move on; the next frame shows normally
    assert "frame **2** of 9" in page_text(at) and not at.button(key="lbl_go").disabled


def test_page_missing_dataset_is_a_clear_message(tmp_path, app: AppFactory) -> None:  # type: ignore[no-untyped-def]
    at = app("--dataset", str(tmp_path / "nope"), "--annotator", "ann")
    assert not at.exception
    assert "Cannot open the dataset." in page_text(at) and "no such directory" in page_text(at)
    (tmp_path / "empty").mkdir()
    at = app("--dataset", str(tmp_path / "empty"), "--annotator", "ann")
    assert not at.exception and "not a GoNoGo dataset" in page_text(at)


def test_page_dataset_without_split_says_what_to_run(tmp_path, app: AppFactory) -> None:  # type: ignore[no-untyped-def]
    ds = make_dataset(tmp_path / "ds", buildings=("alpha", "beta"), frames_per_recording=24)
    at = app(*args(ds))
    assert not at.exception
    assert "no split yet" in page_text(at) and "gonogo-data split" in page_text(at)


def test_page_bad_arguments_are_a_clear_message(app: AppFactory) -> None:
    at = app("--annotator", "ann")
    assert not at.exception and "--dataset DIR is required" in page_text(at)
    at = app("--dataset", "x", "--bogus")
    assert not at.exception and "unknown argument(s) --bogus" in page_text(at)


def test_page_asks_for_a_name_without_annotator(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app("--dataset", str(dataset.layout.root), "--min-view-ms", "0")
    assert "No `--annotator NAME` given" in page_text(at) and not at.button
    at.text_input(key="annotator_name").input("cy").run()
    press(at, "lbl_go")
    assert store_of(dataset).events()[0].annotator == "cy"


def test_page_source_frame_on_request_says_when_unavailable(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset))
    first = candidates(dataset)[0]
    assert "Source frame unavailable" not in page_text(at)
    at.toggle(key=f"src_{first}").set_value(True).run()
    assert "Source frame unavailable: alpha/rec0.bag: source log not found" in page_text(at)


def test_page_warns_when_usage_statistics_are_on(dataset: FactoryDataset, app: AppFactory) -> None:
    assert "usage statistics are on" not in page_text(app(*args(dataset)))
    st_config.set_option("browser.gatherUsageStats", True)  # the `loopback` fixture restores it
    at = app(*args(dataset))
    assert "usage statistics are on" in page_text(at) and at.button(key="lbl_go")


def test_page_refuses_non_loopback_address(dataset: FactoryDataset, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", [str(APP), *args(dataset)])
    old = st_config.get_option("server.address")
    try:
        for address in (None, "0.0.0.0", "192.168.1.20"):
            st_config.set_option("server.address", address)
            at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S).run()
            text = page_text(at)
            assert "Refusing to serve on a network address." in text and "--server.address 127.0.0.1" in text
            assert not at.button and not dataset.layout.labels_db.exists()
        token = "t0ken-for-the-test-0123"
        monkeypatch.setattr(sys, "argv", [str(APP), "--dataset", str(dataset.layout.root), "--min-view-ms", "0",
                                          "--allow-remote", "--token", token])
        at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S)
        at.query_params["token"] = token
        at.run()
        assert "Refusing" not in page_text(at) and not at.button
        at.text_input(key="annotator_name").input("remote-ann").run()
        assert at.button(key="lbl_go")
    finally:
        st_config.set_option("server.address", old)
