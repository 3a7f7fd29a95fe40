"""Checks that a file is a readable HierarchicalSAC model zip before SB3's ``load`` unpickles it, so that a
missing, truncated or foreign file gets an error that names the problem."""

from __future__ import annotations

import io
import json
import pathlib
import zipfile
from typing import Any


def check_model_file(path: str | pathlib.Path | io.BufferedIOBase, variant: str | None) -> dict[str, Any]:
    """The saved attributes (SB3's ``data``) of a readable HierarchicalSAC zip (of ``variant``, if given), else
    ValueError / FileNotFoundError."""
    if isinstance(path, (str, pathlib.Path)):
        path = pathlib.Path(path)
        if not path.exists() and path.suffix != ".zip":
            path = path.with_suffix(".zip")
        if not path.exists():
            raise FileNotFoundError(f"no model file at {str(path)!r}")
    name = repr(str(path)) if isinstance(path, pathlib.Path) else "the model stream"
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                # a cut-off model zip can look like the (nested) zip of one of its members
                raise ValueError(
                    f"{name} is not a readable SB3 model zip: truncated or corrupt, or not a model "
                    f"(no 'data' / 'policy.pth' inside; found {sorted(names)[:5]})"
                )
            bad = archive.testzip()
            if bad is not None:
                raise ValueError(f"{name} is corrupt (bad CRC in {bad!r})")
            data = json.loads(archive.read("data"))
    except zipfile.BadZipFile:
        raise ValueError(f"{name} is not a readable model zip (truncated or corrupt)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{name} is corrupt: its 'data' entry is not valid JSON ({err})") from None
    finally:
        if hasattr(path, "seek"):
            path.seek(0)
    if not isinstance(data, dict):
        raise ValueError(f"{name} is corrupt: its 'data' entry holds a {type(data).__name__}, not the model's attributes")
    if "level_options" not in data or "subgoal_indices" not in data:
        kind = data.get("policy_class", {}).get("__module__", "an unknown algorithm")
        raise ValueError(f"{name} is not a HierarchicalSAC model (its policy comes from {kind})")
    if variant is not None and data.get("variant") != variant:
        raise ValueError(f"{name} holds variant {data.get('variant')!r}, not the requested {variant!r}")
    return data
