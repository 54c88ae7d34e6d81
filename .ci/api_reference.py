"""Build the API reference with pdoc, every warning an error: ``python .ci/api_reference.py OUT_DIR``.

pdoc walks a package's submodules unless the package defines ``__all__``; the submodules of
those packages (needleplan.io, needleplan.plots, ...) are named here, so that every module
gets its page and none is given twice (pdoc warns about that).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import warnings


def modules() -> list[str]:
    import needleplan

    names = ["needleplan"] + [f"needleplan.{m.name}" for m in pkgutil.iter_modules(needleplan.__path__)
                              if m.name != "__main__"]
    for info in pkgutil.walk_packages(needleplan.__path__, "needleplan."):
        parent = info.name.rsplit(".", 1)[0]
        if parent != "needleplan" and hasattr(importlib.import_module(parent), "__all__"):
            names.append(info.name)
    return names


#: Warnings that are pdoc's, not the docstrings': it evaluates the string annotations of a
#: NamedTuple's generated constructor outside the module that imports numpy as np. Named one
#: by one, so that any other warning still fails the build.
KNOWN = (r"Error parsing type annotation ForwardRef\('np\.ndarray'\) for "
         r"needleplan\.timing\.jerk_nlp\.(MotionAtNodes|NodeDerivatives)\.__init__\.",)


def main() -> None:
    warnings.simplefilter("error")
    for message in KNOWN:
        warnings.filterwarnings("ignore", message=message)
    import pdoc

    pdoc.render.configure(docformat="numpy")
    pdoc.pdoc(*modules(), output_directory=__import__("pathlib").Path(sys.argv[1]))


if __name__ == "__main__":
    main()
