"""``plugins --json`` gives each option's type, default and description, and the reference
page of the built-in plugins (docs/plugins.md) is generated from the code and kept current."""

from __future__ import annotations

import json
from pathlib import Path

from gesturebench.cli import main
from gesturebench.commands.plugins import REFERENCE, reference_markdown

ROOT = Path(__file__).resolve().parents[1]


def test_plugins_json_gives_each_options_type_default_and_description(capsys) -> None:
    assert main(["plugins", "--json", "--lazy"]) == 0
    doc = json.loads(capsys.readouterr().out)
    synthetic = next(e for e in doc["datasets"] if e["name"] == "synthetic")
    fields = {f["name"]: f for f in synthetic["option_fields"]}
    assert fields["users"] == {"name": "users", "type": "int", "default": 8,
                               "required": False, "description": "users (B, C, ...)"}
    assert fields["unlabeled"]["type"] == "Literal['drop', 'class']"
    assert [f["name"] for f in synthetic["option_fields"]] == sorted(synthetic["options"],
                                                                     key=list(fields).index)


def test_the_reference_page_is_generated_from_the_code() -> None:
    page = (ROOT / REFERENCE).read_text()
    assert page == reference_markdown(), (
        f"{REFERENCE} is stale: run `gesturebench plugins --markdown > {REFERENCE}`")
    for name in ("linear", "mstcn++", "synthetic", "within-task", "local"):
        assert f"### `{name}`" in page
