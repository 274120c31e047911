"""AppTest runs of the grid view, remapped keys, escaped data strings, the Host check, the token and the ranking
note, against a real dataset (Parquet + PNG + SQLite label store)."""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest

from labeling_app.gate import host_name, host_refusal
from pipeline.curation.sets import read_queue
from pipeline.curation.split import make_split
from tests.factories import FactoryDataset, make_dataset
from tests.labeling_app.conftest import APP, TIMEOUT_S, AppFactory, store_of
from tests.labeling_app.test_streamlit_app import args, candidates, page_source, page_text, press

EVIL = "[x](https://e.invalid/a)![i](https://e.invalid/i.png)"
EVIL_BUILDING = "**b**_[y](https://example.invalid/b)"


def _grid(at: AppTest) -> AppTest:
    at.sidebar.radio(key="label_view").set_value("grid").run()
    assert not at.exception, at.exception
    return at


def test_grid_marks_commit_and_undo_a_page(dataset: FactoryDataset, app: AppFactory) -> None:
    at = _grid(app(*args(dataset)))
    q = candidates(dataset)
    assert "Grid · Negative candidates · train" in page_text(at)
    alts = [img.proto.imgs[0].alt for img in at.image]
    assert alts == q[:9]  # the queue holds 9 candidates: one page of up to 10 cells
    assert [b.proto.shortcut for b in at.button if b.key.startswith("gbtn_")] == list("123456789")
    press(at, "gbtn_1")            # cell 2: NO GO
    press(at, "gbtn_4")            # cell 5: NO GO ...
    press(at, "gbtn_4")            # ... again: unsure
    press(at, "gbtn_6")            # cell 7: NO GO, again unsure, again unmarked
    press(at, "gbtn_6")
    press(at, "gbtn_6")
    assert store_of(dataset).events() == []  # marks are not labels
    assert at.button(key="grid_commit").proto.label == "Commit the page: 2 marked, 7 GO"
    press(at, "grid_commit")
    events = store_of(dataset).events()
    assert [(e.frame_id, e.label) for e in events] == [
        (f, {1: "no_go", 4: "unsure"}.get(i, "go")) for i, f in enumerate(q[:9])]
    assert {e.queue for e in events} == {"train/candidates"}
    assert {e.labeled_at for e in events} == {events[0].labeled_at}  # one transaction
    assert "Saved the page: 7 GO, 1 NO GO, 1 unsure." in page_text(at)
    assert "You have labelled every frame of this queue (9)" in page_text(at)
    press(at, "grid_undo")  # the whole page comes back, with its marks
    store = store_of(dataset)
    assert [e.label for e in store.events()[9:]] == ["retract"] * 9 and store.current_for("ann") == {}
    assert "Undid the last page (9 labels)" in page_text(at)
    assert at.button(key="grid_commit").proto.label == "Commit the page: 2 marked, 7 GO"
    assert at.button(key="gbtn_1").proto.label == "NO GO" and at.button(key="gbtn_4").proto.label == "unsure"
    press(at, "grid_undo")
    assert "Nothing to undo in this queue." in page_text(at)


def test_grid_commit_too_soon_is_ignored(dataset: FactoryDataset, app: AppFactory) -> None:
    at = _grid(app("--dataset", str(dataset.layout.root), "--annotator", "ann", "--min-view-ms", "60000"))
    press(at, "grid_commit")
    assert store_of(dataset).events() == [] and "Ignored a key pressed" in page_text(at)


def test_grid_pages_through_a_longer_queue(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset, "ann", "--view", "grid", "--queue", "positives"))
    press(at, "grid_commit")  # 5 positives reviewed at once
    assert [e.label for e in store_of(dataset).events()] == ["go"] * 5
    at.sidebar.radio(key="queue_kind").set_value("candidates").run()
    press(at, "gbtn_0")
    press(at, "grid_commit")
    assert store_of(dataset).events()[5].label == "no_go"


def test_remapped_keys_are_on_the_buttons(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset, "ann", "--keys", "go=1,no_go=0,unsure=2", "--keys", "commit=Enter"))
    shortcuts = {b.key: b.proto.shortcut for b in at.button}
    assert (shortcuts["lbl_go"], shortcuts["lbl_no_go"], shortcuts["lbl_unsure"], shortcuts["lbl_undo"]) == \
        ("1", "0", "2", "z")
    assert "Keys: 1 GO · 0 NO GO · 2 unsure · z undo" in page_text(at)
    press(at, "lbl_no_go")
    assert store_of(dataset).events()[0].label == "no_go"
    _grid(at)
    assert at.button(key="grid_commit").proto.shortcut == "enter"
    assert "Enter commit the page" in page_text(at)


def test_colliding_remap_is_refused_on_the_page(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app(*args(dataset, "ann", "--keys", "go=u"))
    assert not at.exception and not at.button
    assert "--keys: unsure=u collides with go=u in the one-by-one view" in page_text(at)


@pytest.fixture
def evil_dataset(tmp_path: Path) -> FactoryDataset:
    """A dataset whose building names are Markdown, split with that building in train."""
    ds = make_dataset(tmp_path / "evil", buildings=(EVIL_BUILDING, "beta", "gamma"), frames_per_recording=48)
    make_split(ds.layout, ["gamma"], seed=0, positives=5, negatives=3)
    return ds


def _link(markdown: str) -> bool:
    """Whether Markdown link or image syntax (``[text](url)``, unescaped) is left outside code spans."""
    outside = re.sub(r"(`+)(.+?)\1", "", markdown)
    return re.search(r"(?<!\\)\]\(", outside) is not None


def test_data_strings_render_as_text(evil_dataset: FactoryDataset, app: AppFactory) -> None:
    ds = evil_dataset
    q = read_queue(ds.layout, "train", "candidates")
    store = store_of(ds)
    store.add(q[1], "go", EVIL)  # an annotator name that is a link and a remote image
    at = app(*args(ds, "ann"))
    src = page_source(at)
    # no link or image syntax survives outside code spans (shown literally); the names read the same on screen
    assert not _link(src)
    assert f"primary {EVIL}" in page_text(at).replace("**", "") and EVIL_BUILDING in page_text(at)
    assert not any(_link(c) for img in at.image for c in img.captions)
    at.sidebar.radio(key="view").set_value("Review").run()
    assert not at.exception
    assert not _link(page_source(at)) and f"by {EVIL}" in page_text(at)
    at.sidebar.radio(key="view").set_value("Status").run()
    assert not at.exception and not _link(page_source(at))


def test_typed_annotator_name_is_validated(dataset: FactoryDataset, app: AppFactory) -> None:
    at = app("--dataset", str(dataset.layout.root), "--min-view-ms", "0")
    at.text_input(key="annotator_name").input("bad\u202ename").run()
    assert "control or non-printable character(s) U+202E" in page_text(at) and not at.button
    at.text_input(key="annotator_name").input("good name").run()
    press(at, "lbl_go")
    assert store_of(dataset).events()[0].annotator == "good name"


@pytest.mark.parametrize(("headers", "refused"), [
    ({}, False),  # no HTTP request (AppTest)
    ({"Host": "127.0.0.1:8501", "Origin": "http://127.0.0.1:8501"}, False),
    ({"Host": "localhost:8501"}, False),
    ({"Host": "[::1]:8501", "Origin": "http://[::1]:8501"}, False),
    ({"Host": "attacker.example:8501", "Origin": "http://attacker.example:8501"}, True),
    ({"Host": "127.0.0.1:8501", "Origin": "http://attacker.example"}, True),
    ({"Host": "192.168.1.20:8501"}, True),
    ({"Origin": "http://127.0.0.1:8501"}, True),  # headers, but no Host
    ({"Host": "127.0.0.1:8501", "Origin": "null"}, True),  # a sandboxed frame of another site
])
def test_host_refusal(headers: dict[str, str], refused: bool) -> None:
    assert (host_refusal(headers, allow_remote=False) is not None) is refused
    assert host_refusal(headers, allow_remote=True) is None
    assert host_name("[::1]:8501") == "::1" and host_name("http://a.example:1/x") == "a.example"


def test_token_gate_shows_nothing_without_the_token(dataset: FactoryDataset,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    token = "s3cret-token-for-this-test"
    monkeypatch.setattr(sys, "argv", [str(APP), "--dataset", str(dataset.layout.root), "--min-view-ms", "0",
                                      "--allow-remote", "--token", token])
    first = candidates(dataset)[0]
    for sent in (None, "wrong-token-0000000000"):
        at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S)
        if sent:
            at.query_params["token"] = sent
        at.run()
        text = page_text(at)
        assert "needs its access token" in text and not at.button and not at.image
        assert first not in text and "alpha" not in text and str(dataset.layout.root) not in text
    at.text_input(key="token_input").input("still-wrong-0000000").run()
    assert "That is not the token." in page_text(at) and not at.image
    at.text_input(key="token_input").input(token).run()  # typed in: accepted, then the name
    assert "needs its access token" not in page_text(at)
    at.text_input(key="annotator_name").input("visitor").run()
    press(at, "lbl_no_go")
    ev = store_of(dataset).events()[0]
    assert (ev.frame_id, ev.label, ev.annotator) == (first, "no_go", "visitor")


def test_ranking_note_and_test_split_stays_random(dataset: FactoryDataset, app: AppFactory,
                                                  tmp_path: Path) -> None:
    from pipeline.curation.ranking import candidate_pool, write_ranking

    pool = candidate_pool(dataset.layout)
    # scores given here (a model's come from training.ranking, tested with a real run in tests/training)
    scores = {f: float(i % 7) for i, f in enumerate(pool.frame_ids)}
    write_ranking(dataset.layout, pool, scores, order="anomaly", model=str(tmp_path / "runs" / "unsup"),
                  variant="gan+invgen", fingerprint="f" * 64)
    at = app(*args(dataset))
    text = page_text(at)
    assert "Candidates ranked by the anomaly score A of the unsupervised model" in text and "run `unsup`" in text
    first = candidates(dataset)[0]
    assert scores[first] == 6.0 and "frame **1** of 96 · not labelled by you yet · A = 6" in text
    at.sidebar.radio(key="split").set_value("test").run()
    assert "The test candidates keep their seeded random order: a ranked test set would be a biased" in \
        page_text(at)
    shutil.rmtree(tmp_path / "runs", ignore_errors=True)


def test_generated_token_is_printed_with_the_url(dataset: FactoryDataset, monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from labeling_app import gate

    monkeypatch.setattr(gate, "_generated", None)
    monkeypatch.delenv(gate.TOKEN_ENV, raising=False)
    monkeypatch.setattr(sys, "argv", [str(APP), "--dataset", str(dataset.layout.root), "--allow-remote"])
    at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S).run()
    assert "needs its access token" in page_text(at) and not at.image
    printed = re.search(r"http://\S+/\?token=(\S+)", capsys.readouterr().err)
    assert printed is not None and len(printed.group(1)) >= 24
    at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S)
    at.query_params["token"] = printed.group(1)
    at.run()
    assert "needs its access token" not in page_text(at) and "Your name" in " ".join(
        w.label for w in at.text_input)
    assert capsys.readouterr().err.count("token=") == 0  # generated once per server process
