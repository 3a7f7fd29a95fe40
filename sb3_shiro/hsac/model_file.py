"""What ``HierarchicalSAC.load`` checks before SB3's ``load`` unpickles a file: that it is a readable HierarchicalSAC
model zip (a missing, truncated or foreign file gets an error that names the problem), of the variant asked for, and
that the keywords given would not change what the saved networks were built from."""

from __future__ import annotations

import io
import json
import pathlib
import zipfile
from collections.abc import Collection
from typing import Any

import numpy as np

from sb3_shiro.hsac.config import LEVEL_KEYWORDS, SHARED_KEYWORDS, HierarchyConfig

#: What ``load`` keeps as saved: the subgoals' period, key, dims and limits shape the networks' inputs and the
#: segments the saved buffers hold.
FIXED_AT_LOAD = ("subgoal_freq", "subgoal_key", "subgoal_indices", "subgoal_limits")


def check_model_file(path: str | pathlib.Path | io.BufferedIOBase) -> dict[str, Any]:
    """The saved attributes (SB3's ``data``) of a readable HierarchicalSAC zip, else ValueError / FileNotFoundError."""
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
    return data


def saved_config(data: dict[str, Any]) -> HierarchyConfig:
    """The hierarchy settings of a saved model's ``data``."""
    shared = {key: data[key] for key in SHARED_KEYWORDS if key in data}
    return HierarchyConfig.from_saved(data["variant"], data.get("reference", "paper"), data["level_options"], shared)


def check_load(path: str | pathlib.Path | io.BufferedIOBase, kwargs: dict[str, Any], options: Collection[str]) -> None:
    """Refuse, with a clear message, a missing, truncated or foreign file, one of another ``variant`` than a
    ``variant=`` keyword names, a keyword that would change the saved subgoals (``FIXED_AT_LOAD``) or levels (their
    learners and settings, ``reference``, ``low_zero_xy``), a shared setting no saved level reads, and a keyword that
    is none of ``options`` (the constructor's) nor of the saved attributes. ``kwargs`` (``load``'s) loses the keywords
    that equal the saved ones and that the constructor alone reads: SB3 would set them as attributes that nothing
    reads."""
    data = check_model_file(path)
    config = saved_config(data)
    variant = kwargs.pop("variant", None)
    if variant is not None and not config.same_variant(variant, data["variant"]):
        shown = repr(str(path)) if isinstance(path, (str, pathlib.Path)) else "the model stream"
        raise ValueError(f"{shown} holds variant {data.get('variant')!r}, not the requested {variant!r}")
    for key in FIXED_AT_LOAD:
        given = kwargs.pop(key, None)  # equal to the saved ones, they change nothing; subgoal_limits is no attribute
        saved = data.get("subgoal_high" if key == "subgoal_limits" else key)
        if given is not None and not _same_setting(given, saved):
            raise ValueError(
                f"load cannot change {key} (saved: {saved!r}, given: {given!r}): it shapes the model's subgoals "
                "(its networks' inputs and the segments its buffers hold); train a new model to change it"
            )
    given = {key: kwargs.pop(key) for key in LEVEL_KEYWORDS if key in kwargs}
    changed = config.load_changes(given, kwargs.pop("reference", None))
    if "low_zero_xy" in kwargs and not _same_setting(kwargs["low_zero_xy"], data.get("low_zero_xy", False)):
        changed.append(("low_zero_xy", data.get("low_zero_xy", False), kwargs["low_zero_xy"]))
    kwargs.pop("low_zero_xy", None)
    if changed:
        what = "; ".join(f"{key} (saved: {saved!r}, given: {value!r})" for key, saved, value in changed)
        raise ValueError(
            f"load cannot change {what}: the levels' learners, temperatures, noise and inputs are built into the "
            "saved networks and optimisers; train a new model to change them"
        )
    config.refuse_unread({key: kwargs[key] for key in SHARED_KEYWORDS if key in kwargs})
    unknown = sorted(set(kwargs) - set(options) - set(data))
    if unknown:  # SB3 would set them as attributes that nothing reads
        raise TypeError(f"load got keywords that are no option of HierarchicalSAC: {unknown}")


def _same_setting(given: Any, saved: Any) -> bool:
    """Whether a ``load`` keyword equals the saved value (numbers and sequences by value, e.g. a tuple and a list,
    and one number and a list of it: a single subgoal limit or index is saved as a list)."""
    if isinstance(given, str) or isinstance(saved, str) or saved is None:
        return given == saved
    try:
        flat = [np.asarray(v, dtype=np.float64).reshape(-1) for v in (given, saved)]
        return bool(np.array_equal(*flat))
    except (TypeError, ValueError):
        return False
