"""gesturebench-example-dataset: registers the ``folders`` dataset."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_datasets(register: Any) -> None:
    # dataset.py imports OpenCV (through gesturebench.data.video): a string keeps it lazy.
    register("folders", "gesturebench_example_dataset.dataset:FoldersDataset",
             options="gesturebench_example_dataset.options:FoldersOptions",
             label="Folders",
             summary="videos in one folder per task, a CSV of gesture segments beside each")
