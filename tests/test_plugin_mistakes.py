"""Registration mistakes say what to fix, in one line that names the plugin, and the kit and
the runtime say the same; a name claimed twice is an error naming both plugins, and a
built-in keeps its names unless a plugin overrides one explicitly."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Any

import pytest
from pydantic import model_validator

from gesturebench import plugins
from gesturebench.errors import GestureBenchWarning, UnknownNameError
from gesturebench.hookspecs import hookimpl
from gesturebench.options import PluginOptions
from gesturebench.plugins import PluginError, PluginHost
from gesturebench.testing import check_plugin_is_lazy

FIXTURES = Path(__file__).parent / "plugins_fixtures"
if str(FIXTURES) not in sys.path:
    sys.path.insert(0, str(FIXTURES))


@pytest.fixture(autouse=True)
def _forget_host():
    yield
    plugins.reset()


def _problems(host: PluginHost) -> dict[str, str | None]:
    return {p["name"]: p["problem"] for p in host.describe()["plugins"]}


def test_a_hook_without_hookimpl_says_so_in_the_runtime_and_the_kit() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(importlib.import_module("gbfix_unmarked"), name="unmarked")
    problem = _problems(host)["unmarked"]
    assert problem is not None
    assert problem.startswith("gesturebench_register_heads is not decorated with @hookimpl")
    assert "from gesturebench.hookspecs import hookimpl" in problem
    with pytest.raises(AssertionError) as kit:
        check_plugin_is_lazy("gbfix_unmarked")
    assert problem in str(kit.value)


def test_an_options_model_that_is_no_plugin_options_is_one_line() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(importlib.import_module("gbfix_bad_options"), name="bad_options")
    with pytest.raises(PluginError) as runtime:
        host.registry("heads").get("badly-optioned").options_model()
    message = str(runtime.value)
    assert "\n" not in message
    assert message.startswith("plugin 'bad_options': head 'badly-optioned': options model "
                              "'gbfix_bad_options:NotAModel' is NotAModel, not a pydantic "
                              "model: declare it as `class MyOptions(PluginOptions)`")
    with pytest.raises(AssertionError) as kit:
        check_plugin_is_lazy("gbfix_bad_options")
    assert message.split(": ", 2)[2] in str(kit.value)


def test_an_unknown_name_says_where_names_come_from() -> None:
    host = PluginHost(load_entry_points=False)
    with pytest.raises(UnknownNameError, match="entry point in the group 'gesturebench'"):
        host.registry("encoders").get("my-encoder")


def _claimer(kind: str, name: str, **declared: Any) -> Any:
    class Claimer:
        pass

    @hookimpl
    def hook(register: Any) -> None:
        register(name, "gbfix_objects:CentroidHead", summary="mine", **declared)

    setattr(Claimer, f"gesturebench_register_{kind}", staticmethod(hook))
    return Claimer()


def test_claiming_a_built_in_name_is_one_line_and_the_built_in_keeps_working() -> None:
    host = PluginHost()
    host.register(_claimer("heads", "linear"), name="myheads")
    plugins.reset(host)
    problems = _problems(host)
    assert problems["mstcn"] is None  # the built-in is not blamed
    assert problems["myheads"] == (
        "head 'linear' of plugin 'myheads' is ignored: the built-in plugin 'mstcn' has that "
        "name; rename yours, register it with override=True to replace the built-in, or set "
        "GESTUREBENCH_DISABLE_PLUGINS=mstcn")
    heads = host.registry("heads")
    with pytest.warns(GestureBenchWarning, match="of plugin 'myheads' is ignored"):
        assert heads.get("linear").plugin == "mstcn"
    assert heads.get("mstcn++").plugin == "mstcn"
    head = heads.create("linear", in_dim=4, num_classes=3)
    assert type(head).__module__.startswith("gesturebench_mstcn")


def test_an_explicit_override_takes_the_name() -> None:
    host = PluginHost()
    host.register(_claimer("heads", "linear", override=True), name="myheads")
    assert _problems(host)["myheads"] is None
    assert host.registry("heads").get("linear").plugin == "myheads"


def test_a_name_two_plugins_claim_is_an_error_naming_both() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(_claimer("heads", "gru"), name="first")
    host.register(_claimer("heads", "gru"), name="second")
    problems = _problems(host)
    want = ("head 'gru' is registered by both 'first' and 'second': set "
            "GESTUREBENCH_DISABLE_PLUGINS=second (or first), or register one of them with "
            "override=True")
    assert problems["first"] == problems["second"] == want
    with pytest.raises(PluginError, match="registered by both 'first' and 'second'"):
        host.registry("heads").get("gru")


def test_a_misspelt_capability_fails_a_built_in_style_registration() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(_claimer("heads", "matcher", capabilities=("label-text",)), name="mine")
    message = host.describe()["plugins"][0]["error"]
    assert message == ("plugin 'mine': head 'matcher': unknown capability 'label-text' (did you "
                       "mean 'label-texts'?); heads may declare: default, label-texts, "
                       "video-users")
    assert "matcher" not in host.registry("heads")


def test_a_third_party_plugin_with_bad_capabilities_is_broken_in_one_line_each() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(importlib.import_module("gbfix_bad_capability"), name="bad_capability")
    (listed,) = host.describe()["plugins"]
    # both hooks fail; the first (in hook order) is the plugin's error
    assert listed["error"] == (
        "plugin 'bad_capability': encoder 'typo-encoder': unknown capability 'txet' (did you "
        "mean 'text'?); encoders may declare: no-pixels, reads-files, text")
    assert not host.registry("encoders").names() and not host.registry("heads").names()
    with pytest.raises(AssertionError) as kit:
        check_plugin_is_lazy("gbfix_bad_capability")
    assert "encoder 'typo-encoder': unknown capability 'txet' (did you mean 'text'?)" in \
        str(kit.value)


def test_a_capability_of_another_kind_is_refused() -> None:
    from gesturebench.capabilities import capability_problem

    assert capability_problem("heads", ("in-process",)) == (
        "capability 'in-process' is for executors, not heads; heads may declare: default, "
        "label-texts, video-users")
    assert capability_problem("encoders", "text") == (
        "capabilities='text' is a string, not a tuple of names: write capabilities=('text',)")
    assert capability_problem("encoders", ("text", "no-pixels")) is None


def test_every_capability_is_in_the_table_and_the_built_ins_declare_only_those() -> None:
    from gesturebench.capabilities import CAPABILITIES, markdown_table

    table = markdown_table()
    for name, cap in CAPABILITIES.items():
        assert f"| `{name}` | {', '.join(sorted(cap.kinds))} | {cap.meaning} |" in table
    host = PluginHost()
    doc = host.describe()
    assert all(p["error"] is None for p in doc["plugins"]), doc["plugins"]
    declared = {c for kind in plugins.KINDS for e in doc[kind] for c in e["capabilities"]}
    assert declared == set(CAPABILITIES)  # each one is used, so none is dead


class _WindowOptions(PluginOptions):
    """A head whose two options must agree: no single field can refuse the pair."""

    window: int = 4
    stride: int = 1

    @model_validator(mode="after")
    def _stride_fits(self) -> _WindowOptions:
        if self.stride > self.window:
            raise ValueError(f"stride {self.stride} is longer than the window {self.window}")
        return self


def test_a_head_refuses_an_option_combination_at_validate_without_being_imported(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gesturebench.cli import main

    host = PluginHost()
    host.register(_claimer("heads", "windowed", options=_WindowOptions), name="windowed")
    plugins.reset(host)
    suite = tmp_path / "suite.yaml"
    suite.write_text(f"name: combo\ndataset: {{name: jigsaws, root: {tmp_path / 'none'}}}\n"
                     "folds: [B]\n"
                     "head: {name: windowed, window: 2, stride: 3}\n"
                     "experiments:\n  - name: e\n    protocol: within-task\n"
                     "    encoders: [clip-vit-b16]\n")
    sys.modules.pop("gbfix_objects", None)
    capsys.readouterr()
    assert main(["validate", str(suite)]) == 2
    out = capsys.readouterr()
    assert (out.out + out.err).strip().splitlines() == [
        f"error: {suite}:4: head: head 'windowed' options: stride 3 is longer than "
        "the window 2 (plugin 'windowed')"]
    assert "gbfix_objects" not in sys.modules  # refused from the options model alone
    suite.write_text(suite.read_text().replace("stride: 3", "stride: 2"))
    assert main(["validate", str(suite)]) == 0


def test_a_name_of_a_plugin_that_is_off_says_so(monkeypatch) -> None:
    """An encoder of a disabled plugin is not "not installed": the message names the
    installed plugins that are off (and those disabled because they need one)."""
    monkeypatch.setenv("GESTUREBENCH_DISABLE_PLUGINS", "clip")
    host = PluginHost()
    with pytest.raises(UnknownNameError) as err:
        host.registry("encoders").get("clip-vit-b16")
    assert str(err.value).endswith(
        "installed plugins that are off may register it: bridge_prompt, clip, papercode "
        "(GESTUREBENCH_DISABLE_PLUGINS, or a plugin they need is off; `gesturebench plugins` "
        "says which)")


def test_a_misspelt_plugin_to_disable_is_warned(monkeypatch) -> None:
    monkeypatch.setenv("GESTUREBENCH_DISABLE_PLUGINS", "clipp")
    with pytest.warns(GestureBenchWarning, match=r"GESTUREBENCH_DISABLE_PLUGINS names 'clipp', "
                                                 r"which is no installed plugin \(did you mean "
                                                 r"'clip'\?\)"):
        host = PluginHost()
    assert host.registry("encoders").get("clip-vit-b16").plugin == "clip"
