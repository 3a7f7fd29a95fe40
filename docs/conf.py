"""Sphinx configuration of the sb3-shiro documentation (``make docs`` builds it into build/docs/html)."""

from __future__ import annotations

import os
import sys
import warnings

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
# the checkout's root: its sb3_shiro (before any installed copy, so autodoc reads the code beside these pages) and
# the benchmarks package, for the pages that quote it
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(__file__))  # _ext: the directives below

import sb3_shiro  # noqa: E402

# sphinx-autodoc-typehints 3.6 calls an API Sphinx 10 will remove; the notice is about that package, not these docs
warnings.filterwarnings("ignore", message=".*set_application.*is deprecated", category=DeprecationWarning)

project = "sb3-shiro"
author = "sb3-shiro contributors"
copyright = "sb3-shiro contributors, MIT licence"
release = sb3_shiro.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx_autodoc_typehints",
    "sphinx_copybutton",
    "_ext.cli_help",
    "_ext.settings_table",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
# docs/results/ and docs/figures/ hold the studies' data (logs, CSVs, the scripts' own reports and protocols):
# pages embed and link their files, and include a report on purpose where they quote one whole
exclude_patterns = ["results/**", "figures/**", "_ext/**", "conftest.py"]
templates_path: list[str] = []
html_static_path = ["_static"]
html_css_files = ["custom.css"]

# ------------------------------------------------------------------ MyST
myst_enable_extensions = ["colon_fence", "deflist", "attrs_inline"]
# every heading down to ### gets an anchor, so pages link to sections as [text](page.md#anchor)
myst_heading_anchors = 3

# ------------------------------------------------------------------ autodoc, napoleon, typehints
autodoc_member_order = "bysource"
# each API page lists the members it documents (the modules hold helpers that are not part of the API)
autodoc_default_options: dict[str, object] = {}
# a method without a docstring of its own (step, reset, render) gets none, rather than Gymnasium's or SB3's
autodoc_inherit_docstrings = False
# SB3's MaybeCallback holds forward references that cannot be evaluated outside its module: show it by name
autodoc_type_aliases = {"MaybeCallback": "stable_baselines3.common.type_aliases.MaybeCallback"}
autodoc_typehints = "description"
autodoc_class_signature = "mixed"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
typehints_fully_qualified = False
always_document_param_types = False
typehints_document_rtype = True
typehints_use_signature = False

# ------------------------------------------------------------------ cross-references
# Warnings are errors (make docs: -W --keep-going) and every reference is checked (nitpicky), but for names of
# other packages: the build runs offline (no intersphinx inventories), so references into torch, numpy,
# Gymnasium, SB3, sb3-contrib and the standard library cannot resolve and are not reported. References to
# sb3_shiro's own names must resolve.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(th|torch|np|numpy|gym|gymnasium|spaces|stable_baselines3|sb3_contrib|rl_zoo3|optuna|ray|mujoco)\..*"),
    (r"py:.*", r"(numpy\.typing|collections\.abc|typing|argparse|pathlib|os|io|enum|dataclasses|contextlib)\..*"),
    (r"py:.*", r"(Tensor|ndarray|ArrayLike|NDArray|Space|Box|Dict|Env|VecEnv|GymEnv|Schedule|MaybeCallback|BaseCallback)"),
    (r"py:.*", r"(BasePolicy|OffPolicyAlgorithm|BaseAlgorithm|EvalCallback|Logger|ReplayBuffer|GoalEnv|Figure|Axes)"),
    (r"py:.*", r"(Self\w*|T|Any|Callable|Sequence|Mapping|Iterable|Iterator|Optional|Union|NamedTuple|ClassVar)"),
    (r"py:.*", r"(nn\.\w+|optim\.\w+|Module|Parameter|Generator|Path|PathLike|TextIO|BinaryIO)"),
    (r"py:class", r"(int|float|str|bool|list|dict|tuple|set|None|type|object|bytes|callable)"),
    (r"py:.*", r"(matplotlib|pandas|scipy|rliable)\..*"),
    (r"py:.*", r"(ActType|ObsType|RenderFrame|Ellipsis|ArrayLike)"),
    # bases that are internal on purpose: the API pages document the classes built on them
    (r"py:class", r"sb3_shiro\.[\w.]*\._\w+"),
    (r"py:class", r"sb3_shiro\.envs\.goal_utils\.DistanceGoalEnv"),
    # HierarchicalSAC's base that holds its rollout hooks (internal: the class's own page documents the algorithm)
    (r"py:class", r"sb3_shiro\.hsac\.rollouts\.HierarchyRollouts"),
]

# ------------------------------------------------------------------ HTML
html_theme = "furo"
html_title = f"sb3-shiro {release}"
html_theme_options = {
    "source_repository": "",
    "navigation_with_keys": True,
}
# a fence without a language is a program's output (the benchmark pages quote them): shown as plain text
highlight_language = "text"
copybutton_prompt_text = r"\$ |>>> |\.\.\. "
copybutton_prompt_is_regexp = True
copybutton_only_copy_prompt_lines = False


_ATTRIBUTE_TEXT: dict[str, list[str]] = {}


def _keep_attribute_text(app, what, name, obj, options, lines):
    """Our ``#:`` comments and property docstrings are prose, which napoleon would read as "type: description"
    where their first line holds a colon ("Start (x, y, z) of each block, (n, 3): ..."). Napoleon parses the
    functions' and classes' docstrings; an attribute's text is kept as written (saved before napoleon runs,
    put back after it)."""
    if what in ("attribute", "data", "property"):
        _ATTRIBUTE_TEXT[name] = list(lines)


def _restore_attribute_text(app, what, name, obj, options, lines):
    if name in _ATTRIBUTE_TEXT:
        lines[:] = _ATTRIBUTE_TEXT.pop(name)


def _namedtuple_signature_safe(app):
    """sphinx-autodoc-typehints fails on a NamedTuple's generated ``__new__`` (its module is not importable by
    name); such a signature is left as autodoc writes it."""
    import sphinx_autodoc_typehints as typehints

    original = typehints.process_signature

    def process_signature(app, what, name, obj, *args, **kwargs):
        try:
            return original(app, what, name, obj, *args, **kwargs)
        except AttributeError:
            if getattr(obj, "__name__", "") == "__new__":
                return None
            raise

    for listener in list(app.events.listeners.get("autodoc-process-signature", [])):
        if listener.handler is original:
            app.disconnect(listener.id)
            app.connect("autodoc-process-signature", process_signature, priority=listener.priority)


def setup(app):
    app.connect("autodoc-process-docstring", _keep_attribute_text, priority=100)
    app.connect("autodoc-process-docstring", _restore_attribute_text, priority=900)
    _namedtuple_signature_safe(app)
