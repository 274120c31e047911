"""The app's command line and its loopback guard."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from labeling_app.options import AppOptions, OptionsError, address_refusal, is_loopback, parse_options, safe_command

CONFIG = Path(__file__).resolve().parents[2] / "labeling_app" / ".streamlit" / "config.toml"


def test_parse_options_full_and_defaults() -> None:
    o = parse_options(["--dataset", "d", "--annotator", " ann ", "--split", "test", "--queue", "overlap",
                       "--overlap-size", "50", "--overlap-seed", "3", "--view", "grid"])
    assert o == AppOptions(Path("d"), "ann", False, "test", "overlap", 50, 3, label_view="grid")
    r = parse_options(["--dataset", "d", "--allow-remote", "--token", "t" * 20])
    assert r.allow_remote and r.token == "t" * 20 and r.annotator is None
    d = parse_options(["--dataset", "d"])
    assert d.annotator is None and d.split == "train" and d.queue == "candidates" and not d.allow_remote
    assert parse_options(["--dataset", "d", "--split", "val"]).split == "val"


@pytest.mark.parametrize(("argv", "message"), [
    ([], "--dataset DIR is required"),
    (["--dataset", "d", "--nope"], "unknown argument(s) --nope"),
    (["--dataset", "d", "--split", "dev"], "invalid choice: 'dev'"),
    (["--dataset", "d", "--overlap-size", "0"], "--overlap-size must be at least 1"),
    (["--dataset", "d", "--annotator", "a\x1b[31mb"], "--annotator: annotator name with control"),
    (["--dataset", "d", "--annotator", "x" * 65], "--annotator: annotator name of 65 characters (at most 64)"),
    (["--dataset", "d", "--annotator", "   "], "--annotator: empty annotator name"),
    (["--dataset", "d", "--allow-remote", "--annotator", "ann"], "--annotator with --allow-remote"),
    (["--dataset", "d", "--token", "t" * 20], "--token is for --allow-remote"),
    (["--dataset", "d", "--allow-remote", "--token", "short"], "--token must be at least 16"),
    (["--dataset", "d", "--keys", "go=n"], "--keys: no_go=n collides with go=n in the one-by-one view"),
    (["--dataset", "d", "--keys", "commit=1"], "--keys: cell 1=1 collides with commit=1 in the grid view"),
    (["--dataset", "d", "--keys", "go=r"], "c and r are Streamlit's own keys"),
    (["--dataset", "d", "--keys", "fly=1"], "unknown action 'fly'"),
])
def test_parse_options_errors(argv: list[str], message: str) -> None:
    with pytest.raises(OptionsError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_options(argv)


@pytest.mark.parametrize(("address", "loopback"), [
    ("127.0.0.1", True), ("127.0.1.1", True), ("::1", True), ("[::1]", True), ("localhost", True),
    (None, False), ("", False), ("0.0.0.0", False), ("::", False), ("192.168.1.2", False), ("example.org", False),
])
def test_is_loopback(address: str | None, loopback: bool) -> None:
    assert is_loopback(address) is loopback


def test_address_refusal_names_the_exact_command() -> None:
    o = AppOptions(Path("/data/ds"), "ann")
    msg = address_refusal("0.0.0.0", o, 8501)
    assert msg is not None and "`0.0.0.0`" in msg
    assert ("`streamlit run labeling_app --server.address 127.0.0.1 --server.port 8501 "
            "--browser.gatherUsageStats false -- --dataset /data/ds --annotator ann`") in msg
    assert "every network interface" in (address_refusal(None, o) or "")
    assert address_refusal("127.0.0.1", o) is None
    assert address_refusal("0.0.0.0", AppOptions(Path("d"), "a", allow_remote=True)) is None
    assert safe_command(None).endswith("-- --dataset DIR --annotator NAME")


def test_app_config_binds_loopback_without_usage_stats() -> None:
    cfg = tomllib.loads(CONFIG.read_text())
    assert cfg["server"]["address"] == "127.0.0.1"
    assert cfg["browser"]["gatherUsageStats"] is False


def test_parse_options_remaps_keys() -> None:
    keys = parse_options(["--dataset", "d", "--keys", "go=1,no_go=0", "--keys", "unsure=2,previous=ArrowUp"]).keys
    assert (keys["go"], keys["no_go"], keys["unsure"], keys["previous"], keys["undo"]) == ("1", "0", "2", "up", "z")
    assert keys.help_line("single").startswith("Keys: 1 GO · 0 NO GO · 2 unsure · z undo · ↑ previous")
    assert parse_options(["--dataset", "d", "--keys", "commit=Ctrl+Enter"]).keys["commit"] == "ctrl+enter"
