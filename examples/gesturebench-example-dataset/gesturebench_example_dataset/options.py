"""The options of the ``folders`` dataset, for validation (no OpenCV, no torch here).

``root`` and ``tasks`` are declared too: a suite writes them beside the other options.
"""

from pydantic import Field

from gesturebench.options import PluginOptions


class FoldersOptions(PluginOptions):
    root: str | None = Field(None, description="the dataset's folder")
    tasks: list[str] | None = Field(None, description="tasks to serve (default: every task "
                                                      "folder)")
